"""Worked examples of the constraint method, one per constraint kind, and its guarantees."""

import math

import numpy as np
import pytest

from lipsync_core.constraints import Constraint as C
from lipsync_core.curves import Curve, evaluate
from lipsync_core.methods import SolverOptions, animate
from lipsync_core.methods.constraint import _absolute_keys, _bound_pass, solve_track
from lipsync_core.methods.velocity import paper_pass, strict_pass
from lipsync_core.tags import read_tags

OPTS = SolverOptions(ramp=0.12, pause_threshold=0.35)  # the worked examples' timing


def keys(curve: Curve):
    return [(round(t, 9), round(v, 9)) for t, v in zip(curve.t, curve.v, strict=True)]


def test_absolute_key_with_neutral_start_and_end():
    curve, rep = solve_track([(0.3, C.absolute(0.5))], 1.0, "jaw_down", OPTS)
    assert keys(curve) == [(0.18, 0.0), (0.3, 0.5), (0.42, 0.0)]
    assert rep.neutral_keys == 2


def test_min_keyed_only_when_violated():
    held, rep = solve_track([(0.2, C.absolute(0.8)), (0.3, C.minimum(0.5)), (0.4, C.absolute(0.8))],
                            1.0, "jaw_down", OPTS)
    assert 0.3 not in held.t and rep.bound_keys == 0
    assert held(0.3) == pytest.approx(0.8)
    broken, rep = solve_track([(0.3, C.minimum(0.5))], 1.0, "jaw_down", OPTS)
    assert keys(broken) == [(0.18, 0.0), (0.3, 0.5), (0.42, 0.0)]
    assert rep.bound_keys == 1


def test_max_keyed_only_when_violated():
    broken, _ = solve_track([(0.2, C.absolute(0.8)), (0.3, C.maximum(0.5)), (0.4, C.absolute(0.8))],
                            1.0, "jaw_down", OPTS)
    assert (0.3, 0.5) in keys(broken)
    held, rep = solve_track([(0.3, C.maximum(0.5))], 1.0, "jaw_down", OPTS)
    assert 0.3 not in held.t and rep.bound_keys == 0 and held(0.3) == 0.0


@pytest.mark.parametrize("around,expected", [(0.0, 0.2), (0.9, 0.6), (0.4, None)])
def test_range_keys_the_nearest_broken_bound(around, expected):
    kf = [(0.2, C.absolute(around)), (0.3, C.between(0.2, 0.6)), (0.4, C.absolute(around))]
    curve, _ = solve_track(kf, 1.0, "jaw_down", OPTS)
    if expected is None:
        assert 0.3 not in curve.t and curve(0.3) == pytest.approx(0.4)
    else:
        assert (0.3, expected) in keys(curve)


def test_relative_key_is_curve_plus_delta():
    # Before the relative key the curve has keys (0.08, 0), (0.2, 0.2), (0.4, 0.6), (0.52, 0).
    # Tangent at 0.2: secants 0.2/0.12 and 0.4/0.2, Brodlie weights 0.52 and 0.44:
    # d = 0.96 / (0.52 / (5/3) + 0.44 / 2) = 0.96 / 0.532; tangent at 0.4 is 0 (a peak).
    # At s = 0.5: 0.5 * 0.2 + 0.125 * 0.2 * d + 0.5 * 0.6 = 0.4451128.
    kf = [(0.2, C.absolute(0.2)), (0.3, C.relative(0.1)), (0.4, C.absolute(0.6))]
    curve, rep = solve_track(kf, 1.0, "mouth_up", OPTS)
    d = 0.96 / 0.532
    expected = 0.1 + 0.125 * 0.2 * d + 0.3 + 0.1
    assert dict(keys(curve))[0.3] == pytest.approx(expected, abs=1e-9)
    assert rep.relative_keys == 1


def test_relative_is_clipped_to_the_parameter_range():
    curve, _ = solve_track([(0.2, C.absolute(0.95)), (0.3, C.relative(0.2)), (0.4, C.absolute(0.95))],
                           1.0, "mouth_up", OPTS)
    assert dict(keys(curve))[0.3] == 1.0


def test_pause_threshold_returns_to_neutral():
    long_gap, _ = solve_track([(0.2, C.absolute(0.5)), (0.8, C.absolute(0.5))], 1.2, "jaw_down", OPTS)
    assert (0.32, 0.0) in keys(long_gap) and (0.68, 0.0) in keys(long_gap)
    short_gap, _ = solve_track([(0.2, C.absolute(0.5)), (0.5, C.absolute(0.5))], 1.2, "jaw_down", OPTS)
    assert short_gap(0.35) == pytest.approx(0.5)


def test_recheck_repairs_what_the_single_pass_breaks():
    """max 0.2 at 0.25 holds when checked (the curve is 0 there); the min 0.6 key at 0.37 then
    lifts the curve at 0.25 to 0.3. The paper's pass stops there; ours keys 0.2 at 0.25."""
    kf = [(0.25, C.maximum(0.2)), (0.37, C.minimum(0.6))]
    times, cons = [t for t, _ in kf], [c for _, c in kf]
    kt, kv, _ = _absolute_keys(times, cons, 1.0, OPTS)
    st, sv, _ = _bound_pass(kt, kv, times, cons)
    assert (st, sv) == ([0.13, 0.37, 0.49], [0.0, 0.6, 0.0])
    # Zero tangents on 0.13..0.37 (ends of a rise to a peak), s = 0.5: 0.6 * 0.5 = 0.3.
    assert evaluate(Curve.from_keys(st, sv), [0.25])[0] == pytest.approx(0.3)
    curve, rep = solve_track(kf, 1.0, "jaw_down", OPTS)
    assert keys(curve) == [(0.13, 0.0), (0.25, 0.2), (0.37, 0.6), (0.49, 0.0)]
    assert rep.recheck_rounds == 1 and rep.recheck_keys == 1
    # Tangent at 0.25: harmonic mean of 0.2/0.12 and 0.4/0.12 (equal spacing) = 2.2222.
    assert curve.tin[1] == pytest.approx(2 / (0.12 / 0.2 + 0.12 / 0.4))


def test_golden_nice_job(example_path):
    """'Nice job!' (sil nn aa SS CH aa PP sil), velocity pass off, constraints at the tags'
    instants (the paper's reading), hand-checked keys."""
    clip = animate(read_tags(example_path), "constraint", options=SolverOptions(spans=False))
    jaw = clip.curves["jaw_down"]
    # sil 0 -> 0; nn range [0.1, 0.35] broken below -> 0.1; aa min 0.55 -> 0.55; SS max 0.1 -> 0.1;
    # CH range [0.05, 0.2] holds in the single pass (0.08) but the aa key at 0.6 lifts it to
    # 0.3556, so the re-check keys 0.2; aa -> 0.55; PP max 0.2 holds (0.55 * h00(0.6) = 0.1936);
    # sil 0.9 -> 0; end key 1.0.
    assert keys(jaw) == [(0.0, 0.0), (0.12, 0.1), (0.2, 0.55), (0.38, 0.1), (0.5, 0.2), (0.6, 0.55),
                         (0.9, 0.0), (1.0, 0.0)]
    w1, w2 = 2 * 0.08 + 0.12, 0.08 + 2 * 0.12
    assert jaw.tin[1] == pytest.approx((w1 + w2) / (w1 / (0.1 / 0.12) + w2 / (0.45 / 0.08)))
    assert jaw(0.78) == pytest.approx(0.55 * (1 - 3 * 0.36 + 2 * 0.216))
    tongue = clip.curves["tongue_up"]
    assert keys(tongue) == [(0.0, 0.0), (0.12, 0.7), (0.2, -0.2), (0.38, 0.4), (0.5, 0.3),
                            (0.6, -0.2), (0.9, 0.0), (1.0, 0.0)]
    # PP: lips pressed (-0.25) while the jaw is 0.1936 open -> sealed.
    assert clip.curves["mouth_open"](0.78) == pytest.approx(-0.25)
    assert clip.meta["constraints"]["all_met"] and clip.meta["constraints"]["checked"] == 41
    assert clip.meta["recheck"] == {"rounds": 1, "keys_added": 2}


def test_paper_velocity_pass_is_fig5():
    v, moved = paper_pass(np.array([0, 0.1, 0.2]), np.array([0.0, 0.8, 0.0]), 4.0)
    assert v.tolist() == pytest.approx([0.0, 0.4, 0.0]) and moved == 1
    # The scaled key is the left end of the next pair, and earlier pairs are not revisited.
    v, moved = paper_pass(np.array([0, 0.1, 0.2]), np.array([0.5, -0.5, 0.5]), 5.0)
    assert v.tolist() == pytest.approx([0.25, -0.25 * 2 / 3, 0.5 * 2 / 3]) and moved == 3
    v, moved = paper_pass(np.array([0, 0.1]), np.array([0.0, 0.8]), math.inf)
    assert moved == 0


def test_paper_pass_bounds_slopes_not_the_curve_but_strict_does():
    t = np.array([0.0, 0.1, 0.2])
    vp, _ = paper_pass(t, np.array([0.0, 0.8, 0.0]), 4.0)
    x = np.linspace(0, 0.2, 4001)
    assert np.abs(evaluate(Curve.from_keys(t, vp), x, 1)).max() > 4.0 * 1.4  # 1.5x at zero tangents
    vs, moved, sweeps = strict_pass(t, np.array([0.0, 0.8, 0.0]), 4.0)
    assert np.abs(evaluate(Curve.from_keys(t, vs), x, 1)).max() <= 4.0
    assert moved == 1 and sweeps >= 1 and vs[1] == pytest.approx(0.4 / 1.5, rel=1e-6)


def test_velocity_modes_report_moved_keys(example_path):
    tags = read_tags(example_path)
    off = animate(tags, "constraint")
    paper = animate(tags, "constraint", options=SolverOptions(max_velocity=4.0, velocity_mode="paper"))
    strict = animate(tags, "constraint", options=SolverOptions(max_velocity=4.0, velocity_mode="strict"))
    assert off.meta["velocity"] == {"mode": "off", "keys_moved": 0, "exceeded": []}
    assert paper.meta["velocity"]["mode"] == "paper" and paper.meta["velocity"]["keys_moved"] > 0
    assert strict.meta["velocity"]["keys_moved"] >= paper.meta["velocity"]["keys_moved"]
    x = np.linspace(0, 1, 20001)
    assert max(np.abs(strict.curves[p](x) - 0).max() for p in strict.curves) <= 1.0
    peak = max(np.abs(evaluate(c, x, 1)).max() for c in strict.curves.values())
    assert peak <= 4.0
    assert not strict.meta["constraints"]["all_met"]  # the pass traded constraints for speed


def test_per_parameter_velocity():
    from lipsync_core.methods.options import SolverOptions as O
    o = O(max_velocity={"jaw_down": 2.0})
    v = o.velocities()
    assert v["jaw_down"] == 2.0 and math.isinf(v["mouth_open"])
    with pytest.raises(ValueError, match="unknown parameter"):
        O(max_velocity={"jaw": 2.0})
    with pytest.raises(ValueError, match="twice the ramp"):
        O(pause_threshold=0.1, ramp=0.12)


@pytest.mark.parametrize("mode", ["paper", "strict", "contact"])
def test_a_lone_instant_at_zero_in_every_velocity_mode(mode):
    """Found by hypothesis in CI: one PP at t=0 with no duration leaves some tracks with no
    keys at all, which the contact mode's required-key lookup indexed into."""
    from lipsync_core.tags import Tag, TagTrack
    clip = animate(TagTrack(0.0, (Tag(0.0, "PP"),)), "constraint",
                   options=SolverOptions(max_velocity=5.0, velocity_mode=mode))
    assert clip.meta["constraints"]["all_met"]
    assert all(c.t.size >= 1 for c in clip.curves.values())
