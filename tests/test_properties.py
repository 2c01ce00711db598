"""Hypothesis properties of the methods over random tag sequences."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from conftest import tag_tracks, tag_tracks_with_end
from lipsync_core import rig
from lipsync_core.checks import check_constraints
from lipsync_core.curves import Curve, evaluate, segment_peak_speed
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


def contact_objective(v, v0, budget):
    from lipsync_core.methods.velocity import EXCESS_COST

    return float(((v - v0) ** 2).sum() + EXCESS_COST * np.maximum(np.abs(np.diff(v)) - budget, 0).sum())


def random_contact_program(n, seed, vmax, share):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.03, 0.15, n))
    v = rng.uniform(-1, 1, n) * rng.uniform(0.05, 1.0)
    lo, hi = np.full(n, -1.0), np.full(n, 1.0)  # the rig's range
    req = rng.random(n) < share
    lo[req], hi[req] = v[req] - 0.02, v[req] + 0.02
    exact = req & (rng.random(n) < 0.3)  # absolute requirements: lo == hi
    lo[exact] = hi[exact] = v[exact]
    return v, lo, hi, 2 / 3 * vmax * np.diff(t)


@given(st.integers(2, 80), st.integers(0, 2**32 - 1), st.floats(0.5, 20.0), st.floats(0.0, 0.5))
def test_the_windowed_chain_solver_finds_the_general_solvers_optimum(n, seed, vmax, share):
    """The contact pass solves its program only around what must change, with an interior point
    on the chain's tridiagonal structure; the result must be the optimum a general solver
    finds over the whole track: no worse an objective than a 1e-6 error per key would cost at
    the excess's price, and values to 5e-3 of travel. (Values are known less well than the
    objective: with the quadratic's modulus 2, |v - v*|^2 <= f(v) - f*, and the excess's price
    makes f large, so both solvers' 1e-9 relative tolerances leave about 1e-3 in the values.)"""
    from lipsync_core.methods.contact_qp import solve_general_qp
    from lipsync_core.methods.velocity import EXCESS_COST, _qp_windows

    v, lo, hi, budget = random_contact_program(n, seed, vmax, share)
    whole = np.clip(solve_general_qp(v, lo, hi, budget, np.ones(n - 1, dtype=bool), EXCESS_COST)[0], lo, hi)
    windowed, _ = _qp_windows(v, lo, hi, budget)
    assert np.all((windowed >= lo) & (windowed <= hi))
    f_whole, f_win = contact_objective(whole, v, budget), contact_objective(windowed, v, budget)
    assert f_win <= f_whole + 1e-6 * EXCESS_COST * n, (f_win, f_whole)
    assert np.abs(whole - windowed).max() < 5e-3


@given(st.integers(2, 400), st.integers(0, 2**32 - 1), st.floats(0.5, 20.0), st.floats(0.0, 0.5),
       st.floats(0.0, 0.3))
def test_the_chain_solver_and_the_general_solver_agree(n, seed, vmax, share, unlinked):
    """Both solvers of the contact program (the size picks one): the same optimum, with some
    neighbour pairs unlinked as between concatenated tracks."""
    from lipsync_core.methods.contact_qp import solve_chain_qp, solve_general_qp
    from lipsync_core.methods.velocity import EXCESS_COST

    v, lo, hi, budget = random_contact_program(n, seed, vmax, share)
    linked = np.random.default_rng(seed).random(n - 1) >= unlinked
    chain = np.clip(solve_chain_qp(v, lo, hi, budget, linked, EXCESS_COST)[0], lo, hi)
    general = np.clip(solve_general_qp(v, lo, hi, budget, linked, EXCESS_COST)[0], lo, hi)
    assert np.abs(chain - general).max() < 5e-3  # see the windowed test's note on values
    slack = np.where(linked, budget, np.inf)
    f_chain, f_general = contact_objective(chain, v, slack), contact_objective(general, v, slack)
    assert abs(f_chain - f_general) <= 1e-6 * EXCESS_COST * n, (f_chain, f_general)


@given(st.integers(2, 300), st.integers(0, 2**32 - 1), st.floats(0.5, 20.0), st.floats(0.0, 0.5))
def test_tracks_solved_together_are_each_solved_alone(n, seed, vmax, share):
    """Tracks are concatenated into one program with their joins unlinked: each must come out
    as it does alone."""
    from lipsync_core.methods.velocity import contact_pass, contact_pass_many

    rng = np.random.default_rng(seed)
    tracks = []
    for k in range(3):
        v, lo, hi, _ = random_contact_program(max(2, n // (k + 1)), seed + k, vmax, share)
        t = np.cumsum(rng.uniform(0.03, 0.15, len(v)))
        tracks.append((t, v, vmax * (1 + k), lo, hi))
    together = contact_pass_many(tracks)
    for (t, v0, limit, lo, hi), (v, _, _, spans) in zip(tracks, together, strict=True):
        alone = contact_pass(t, v0, limit, lo, hi)[0]
        # the rounds' budget tightening may take another path, so: the same guarantees, and
        # about as small a change
        assert np.all((v >= lo) & (v <= hi))
        peak = segment_peak_speed(Curve.from_keys(t, v))
        assert {float(t[i]) for i in np.flatnonzero(peak > limit * (1 + 1e-6))} == {sp["start"] for sp in spans}
        change, change_alone = ((v - v0) ** 2).sum(), ((alone - v0) ** 2).sum()
        assert change <= 1.05 * change_alone + 1e-6, (change, change_alone)
