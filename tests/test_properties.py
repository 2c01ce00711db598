"""Hypothesis properties of the methods over random tag sequences."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from conftest import tag_tracks, tag_tracks_with_end
from lipsync_core import rig
from lipsync_core.checks import check_constraints
from lipsync_core.curves import evaluate, segment_peak_speed
from lipsync_core.intervals import held_constraints, held_interval
from lipsync_core.methods import SolverOptions, animate
from lipsync_core.metrics import contact_rates
from lipsync_core.visemes import default_visemes

VS = default_visemes()


def dense(clip, n=3000):
    return np.linspace(-0.1, clip.duration + 0.1, n)


@given(tag_tracks(), st.sampled_from(["constraint", "baseline", "dominance"]))
def test_finite_and_within_bounds(tags, method):
    clip = animate(tags, method)
    x = dense(clip)
    for p, curve in clip.curves.items():
        lo, hi = rig.value_range(p)
        y = evaluate(curve, x)
        assert np.all(np.isfinite(y))
        assert np.all(y >= lo - 1e-9) and np.all(y <= hi + 1e-9), p
        assert np.all(np.diff(curve.t) > 0)


@given(tag_tracks(), st.sampled_from(["constraint", "baseline"]))
def test_c1(tags, method):
    clip = animate(tags, method, options=SolverOptions(max_velocity=6.0))
    for curve in clip.curves.values():
        assert np.array_equal(curve.tin, curve.tout)


@given(tag_tracks())
def test_every_constraint_met_without_velocity_limit(tags):
    clip = animate(tags, "constraint")
    check = check_constraints(clip.curves, tags, VS)
    assert not check.violated.any(), check.summary()
    assert clip.meta["constraints"]["all_met"]
    # Independently of the solver's own report: sample each bound over its interval.
    for h in held_constraints(tags, VS):
        if h.constraint.kind != "relative":
            y = clip.curves[h.param](np.linspace(h.start, h.end, 64))
            assert max(h.constraint.violation(float(v)) for v in y) <= 1e-9, h


@given(tag_tracks(), st.floats(0.5, 12.0))
def test_strict_velocity_bound_holds_everywhere(tags, vmax):
    clip = animate(tags, "constraint", options=SolverOptions(max_velocity=vmax, velocity_mode="strict"))
    for curve in clip.curves.values():
        assert segment_peak_speed(curve).max(initial=0.0) <= vmax * (1 + 1e-9)
        y = evaluate(curve, dense(clip, 4000), 1)
        assert np.abs(y).max() <= vmax * (1 + 1e-6)


@given(tag_tracks())
def test_bilabial_closure_kept(tags):
    """The lips are sealed over every PP's span (its closure), at instants and spans alike."""
    clip = animate(tags, "constraint")
    for i, tag in enumerate(tags.tags):
        if tag.viseme == "PP":
            a, b = held_interval(tags, i, VS["PP"].span)
            ap = rig.measure("lip_aperture", clip.evaluate(np.linspace(a, b, 32)))
            assert (ap <= rig.CONTACTS["seal_max_aperture"]).all(), (a, b, ap.max())
    at_onsets = animate(tags, "constraint", options=SolverOptions(spans=False))
    rate = contact_rates(at_onsets, tags, VS)["bilabial_closure"]
    assert rate["hits"] == rate["tags"]


@given(tag_tracks(min_tags=2))
def test_free_parameters_follow_neighbours(tags):
    """Co-articulation: a parameter the tag's viseme leaves free is not pulled to neutral there
    by the constraint method (no key at that tag), unlike the baseline which keys every pose."""
    clip = animate(tags, "constraint")
    for tag in tags.tags:
        free = set(rig.PARAMETERS) - set(VS[tag.viseme].constraints)
        for p in free:
            curve = clip.curves[p]
            on_key = np.isclose(curve.t, tag.time, atol=0, rtol=0)
            # A key can sit there only as a neutral pause key (value 0), never a pose key.
            assert np.all(curve.v[on_key] == 0.0)


@given(tag_tracks())
def test_deterministic(tags):
    a = animate(tags, "constraint", options=SolverOptions(max_velocity=5.0)).to_json()
    b = animate(tags, "constraint", options=SolverOptions(max_velocity=5.0)).to_json()
    assert a == b


@given(tag_tracks_with_end())
def test_every_interval_bound_holds_with_the_limit_off(tags):
    clip = animate(tags, "constraint")
    check = check_constraints(clip.curves, tags, VS)
    assert not check.violated.any(), check.summary()
    for h in held_constraints(tags, VS):  # independently: sample each bound over its interval
        if h.constraint.kind != "relative":
            y = clip.curves[h.param](np.linspace(h.start, h.end, 64))
            assert max(h.constraint.violation(float(v)) for v in y) <= 1e-9, h


@given(tag_tracks_with_end(), st.floats(0.5, 12.0))
def test_contact_mode_keeps_every_contact_and_the_limit_elsewhere(tags, vmax):
    clip = animate(tags, "constraint", options=SolverOptions(max_velocity=vmax))
    check = check_constraints(clip.curves, tags, VS)
    bad = check.violated & check.required
    assert not bad.any(), [(check.param[i], check.time[i], check.viseme[i], check.violation[i])
                           for i in np.flatnonzero(bad)]
    exceeded = {(e["parameter"], e["start"], e["end"]) for e in clip.meta["velocity"]["exceeded"]}
    for p, curve in clip.curves.items():
        peak = segment_peak_speed(curve)
        for i in np.flatnonzero(peak > vmax * (1 + 1e-6)):
            assert (p, float(curve.t[i]), float(curve.t[i + 1])) in exceeded, (p, i, peak[i])
        for e in clip.meta["velocity"]["exceeded"]:
            if e["parameter"] == p:  # a reported span really is over the limit, by what it says
                i = int(np.searchsorted(curve.t, e["start"]))
                assert peak[i] == pytest.approx(e["peak_velocity"]) and e["excess"] > 0


@given(st.integers(2, 60), st.integers(0, 2**32 - 1), st.floats(0.5, 20.0), st.floats(0.0, 0.5))
def test_windowed_qp_is_the_whole_tracks_optimum(n, seed, vmax, share):
    """The contact pass solves its QP only around what must change; the result must be the
    optimum of the QP over the whole track (same values to the solver's tolerance)."""
    from lipsync_core.methods.velocity import _qp_keys, _qp_windows

    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.03, 0.15, n))
    v = rng.uniform(-1, 1, n) * rng.uniform(0.05, 1.0)
    lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
    req = rng.random(n) < share
    lo[req], hi[req] = v[req] - 0.02, v[req] + 0.02
    budget = 2 / 3 * vmax * np.diff(t)
    whole, e_whole = _qp_keys(v, lo, hi, budget)
    windowed, e_win = _qp_windows(v, lo, hi, budget)
    assert np.abs(whole - windowed).max() < 1e-4  # fractions of travel: the solvers' tolerance
    assert abs(e_whole.sum() - e_win.sum()) < 1e-4
