import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from lipsync_core.curves import (
    Curve,
    auto_tangents,
    evaluate,
    segment_jerk,
    segment_peak_accel,
    segment_peak_speed,
    tangent_at,
)


@st.composite
def keys(draw, min_size=2, max_size=30):
    n = draw(st.integers(min_size, max_size))
    gaps = draw(st.lists(st.floats(0.01, 0.5), min_size=n - 1, max_size=n - 1))
    t = np.concatenate([[0.0], np.cumsum(gaps)])
    v = np.array(draw(st.lists(st.floats(-1, 1), min_size=n, max_size=n)))
    return t, v


def test_interior_tangent_is_weighted_harmonic_mean():
    t = np.array([0.0, 0.12, 0.2])
    v = np.array([0.0, 0.1, 0.55])
    d = auto_tangents(t, v)
    s0, s1 = 0.1 / 0.12, 0.45 / 0.08
    w1, w2 = 2 * 0.08 + 0.12, 0.08 + 2 * 0.12
    assert d[1] == pytest.approx((w1 + w2) / (w1 / s0 + w2 / s1))
    assert d[0] == d[2] == 0.0
    assert tangent_at(list(t), list(v), 1) == pytest.approx(d[1])


def test_extremum_and_plateau_get_flat_tangent():
    d = auto_tangents(np.array([0, 1, 2, 3.0]), np.array([0, 1, 0, 0.0]))
    assert d[1] == 0 and d[2] == 0


def test_held_outside_keys_and_single_key():
    c = Curve.from_keys([0.5, 1.0], [0.2, 0.6])
    assert evaluate(c, [-1, 0.5, 1.0, 3]) == pytest.approx([0.2, 0.2, 0.6, 0.6])
    assert evaluate(c, [0.2, 2.0], 1).tolist() == [0.0, 0.0]
    one = Curve.from_keys([0.3], [0.4])
    assert evaluate(one, [0, 1]).tolist() == [0.4, 0.4]


@given(keys())
def test_interpolates_and_never_overshoots(k):
    t, v = k
    c = Curve.from_keys(t, v)
    assert np.allclose(evaluate(c, t), v)
    s = np.linspace(0, 1, 41)[1:-1]
    for i in range(len(t) - 1):
        x = t[i] + s * (t[i + 1] - t[i])
        y = evaluate(c, x)
        lo, hi = min(v[i], v[i + 1]), max(v[i], v[i + 1])
        assert np.all(y >= lo - 1e-12) and np.all(y <= hi + 1e-12)


@given(keys(min_size=3))
def test_c1_at_keys(k):
    t, v = k
    c = Curve.from_keys(t, v)
    assert np.array_equal(c.tin, c.tout)
    eps = 1e-9
    acc = segment_peak_accel(c)
    for i in range(1, len(t) - 1):
        left = evaluate(c, t[i] - eps, 1)
        right = evaluate(c, t[i], 1)
        assert left == pytest.approx(right, abs=2 * eps * max(acc[i - 1], acc[i]) + 1e-9)


@given(keys())
def test_exact_peaks_match_dense_sampling(k):
    t, v = k
    c = Curve.from_keys(t, v)
    peak_v = segment_peak_speed(c)
    peak_a = segment_peak_accel(c)
    jerk = segment_jerk(c)
    s = np.append(np.linspace(0, 1, 2001)[:-1], 1 - 1e-12)
    for i in range(len(t) - 1):
        x = t[i] + s * (t[i + 1] - t[i])
        dv = np.abs(evaluate(c, x, 1))
        assert dv.max() <= peak_v[i] + 1e-9
        assert dv.max() >= peak_v[i] * (1 - 1e-4) - 1e-9
        assert np.abs(evaluate(c, x, 2)).max() <= peak_a[i] + 1e-6
        assert evaluate(c, x[len(x) // 2], 3) == pytest.approx(jerk[i], rel=1e-9, abs=1e-9)


def test_derivatives_match_finite_differences():
    c = Curve.from_keys([0, 0.1, 0.25, 0.4], [0, 0.5, 0.2, 0.9])
    x = np.linspace(0.01, 0.39, 17)
    h = 1e-6
    fd = (evaluate(c, x + h) - evaluate(c, x - h)) / (2 * h)
    assert np.allclose(evaluate(c, x, 1), fd, atol=1e-5)
    fd2 = (evaluate(c, x + h, 1) - evaluate(c, x - h, 1)) / (2 * h)
    assert np.allclose(evaluate(c, x, 2), fd2, atol=1e-3)


@given(keys(min_size=3), st.floats(0.01, 10))
def test_tangent_rule_is_positively_homogeneous(k, scale):
    """The strict velocity pass relies on it: scaling values scales speed exactly."""
    t, v = k
    assert np.allclose(auto_tangents(t, scale * v), scale * auto_tangents(t, v), rtol=1e-9, atol=1e-9)
