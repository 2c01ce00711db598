"""Hypothesis properties of the methods over random tag sequences."""

import sys

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from conftest import ROOT, tag_tracks, tag_tracks_with_end
from lipsync_core import rig
from lipsync_core.constraint_checks import check_constraints
from lipsync_core.curves import Curve, evaluate, segment_peak_speed
from lipsync_core.intervals import held_constraints, held_interval
from lipsync_core.methods import SolverOptions, animate
from lipsync_core.metrics import contact_rates
from lipsync_core.visemes import default_visemes

# the contact program as a general solver states it: the oracle the chain DP is held to
sys.path.append(str(ROOT / "benchmarks"))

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
            a, b = held_interval(tags, i, VS["PP"].span, VS["PP"].hold)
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


@given(st.integers(2, 400), st.integers(0, 2**32 - 1), st.floats(0.5, 20.0), st.floats(0.0, 0.5),
       st.floats(0.0, 0.3), st.booleans())
def test_the_chain_dp_finds_the_general_solvers_optimum(n, seed, vmax, share, unlinked, open_bounds):
    """The contact pass solves its program by dynamic programming along the chain; the result
    must be the optimum Clarabel finds for the program as written (slacks and all), with some
    neighbour pairs unlinked as between concatenated tracks and, sometimes, keys with no bounds:
    inside every bound, an objective no worse than Clarabel's beyond its tolerance, values to
    5e-3 of travel. (Values are known less well than the objective: with the quadratic's
    modulus 2, |v - v*|^2 <= f(v) - f*, and the excess's price makes f large, so Clarabel's 1e-9
    relative tolerances leave about 1e-3 in its values.)"""
    from contact_qp_oracle import solve_general_qp

    from lipsync_core.methods.chain_dp import solve_chain_dp
    from lipsync_core.methods.velocity import EXCESS_COST

    v, lo, hi, budget = random_contact_program(n, seed, vmax, share)
    rng = np.random.default_rng(seed)
    linked = rng.random(n - 1) >= unlinked
    if open_bounds:
        free = rng.random(n) < 0.5
        lo[free], hi[free] = -np.inf, np.inf
    dp = solve_chain_dp(v, lo, hi, budget, linked, EXCESS_COST)[0]
    general = np.clip(solve_general_qp(v, lo, hi, budget, linked, EXCESS_COST)[0], lo, hi)
    assert np.all((dp >= lo) & (dp <= hi))
    slack = np.where(linked, budget, np.inf)
    f_dp, f_general = contact_objective(dp, v, slack), contact_objective(general, v, slack)
    assert f_dp <= f_general + 1e-6 * EXCESS_COST * n, (f_dp, f_general)
    assert np.abs(dp - general).max() < 5e-3


@given(st.integers(1, 200), st.integers(0, 2**32 - 1), st.floats(0.5, 20.0), st.floats(0.0, 0.5))
def test_the_compiled_chain_dp_is_its_python(n, seed, vmax, share):
    """numba compiles the kernel; the same source run as Python gives the same numbers."""
    from lipsync_core.methods.chain_dp import solve_chain_dp
    from lipsync_core.methods.velocity import EXCESS_COST

    if n == 1:
        v, lo, hi, budget = np.array([0.3]), np.array([0.5]), np.array([0.8]), np.zeros(0)
    else:
        v, lo, hi, budget = random_contact_program(n, seed, vmax, share)
    linked = np.ones(n - 1, dtype=bool)
    compiled = solve_chain_dp(v, lo, hi, budget, linked, EXCESS_COST)
    python = solve_chain_dp(v, lo, hi, budget, linked, EXCESS_COST, compiled=False)
    assert np.abs(compiled[0] - python[0]).max() <= 1e-12
    assert np.abs(compiled[1] - python[1]).max(initial=0.0) <= 1e-12


def test_the_chain_dp_on_hand_solved_programs():
    """Programs whose optimum is known by hand: no coupling (each key at its data clipped into
    its bounds); a budget that binds (two keys meet their data halfway, b apart); a price of
    excess below the quadratic's pull (keys 0 and 1, budget 0, cost 0.2: moving each by d costs
    2 d^2 + 0.2 (1 - 2 d), least at d = 0.1, and the pair pays 0.8 of excess)."""
    from lipsync_core.methods.chain_dp import solve_chain_dp

    v, e = solve_chain_dp(np.array([0.0, 1.0, 2.0]), np.array([0.5, -1, -1]),
                          np.array([1.0, 0.5, 5]), np.ones(2), np.zeros(2, dtype=bool), 1e3)
    assert np.allclose(v, [0.5, 0.5, 2.0]) and np.all(e == 0)
    v, e = solve_chain_dp(np.array([0.0, 1.0]), np.full(2, -5.0), np.full(2, 5.0),
                          np.array([0.4]), np.ones(1, dtype=bool), 1e3)
    assert np.allclose(v, [0.3, 0.7]) and np.allclose(e, 0)
    v, e = solve_chain_dp(np.array([0.0, 1.0]), np.full(2, -5.0), np.full(2, 5.0),
                          np.array([0.0]), np.ones(1, dtype=bool), 0.2)
    assert np.allclose(v, [0.1, 0.9]) and np.allclose(e, [0.8])
    with pytest.raises(ValueError, match="lower bound"):
        solve_chain_dp(np.zeros(2), np.array([1.0, 0]), np.array([0.0, 1]), np.ones(1),
                       np.ones(1, dtype=bool), 1.0)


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


@given(st.integers(1, 4), st.integers(0, 2**32 - 1), st.integers(1, 40))
def test_ranges_over_many_curves_at_once_are_each_curves_own(n_curves, seed, n_queries):
    """The checks take every track's interval ranges in one pass over curves laid end to end;
    each must equal the curve's own `range_over`, including intervals before the first key,
    after the last, spanning both, and on one-key curves (curves with turning points too)."""
    from lipsync_core.curves import range_over, range_over_many

    rng = np.random.default_rng(seed)
    curves = []
    for _ in range(n_curves):
        k = int(rng.integers(1, 12))
        t = np.sort(rng.uniform(0, 5, k)) + np.arange(k) * 1e-3
        v = rng.uniform(-1, 1, k)
        d = rng.uniform(-3, 3, k)  # arbitrary tangents: segments that turn
        curves.append(Curve(t, v, d, d.copy()))
    track = rng.integers(0, n_curves, n_queries)
    start = rng.uniform(-1, 6, n_queries)
    end = start + rng.choice([0.0, 0.01, 0.5, 3.0], n_queries)
    low, high = range_over_many(curves, track, start, end)
    for k in range(n_queries):
        lo1, hi1 = range_over(curves[track[k]], start[k], end[k])
        assert low[k] == pytest.approx(lo1[0], abs=1e-9)
        assert high[k] == pytest.approx(hi1[0], abs=1e-9)


@given(st.integers(0, 30), st.integers(0, 60), st.integers(0, 2**32 - 1))
def test_the_compiled_bound_pass_is_its_python(n_keys, n_bounds, seed):
    """The bound pass's loop compiled by numba and run as Python: the same keys, the same count."""
    from lipsync_core.constraints import TOLERANCE
    from lipsync_core.jit import compiled
    from lipsync_core.methods.constraint import _bound_kernel

    rng = np.random.default_rng(seed)
    kt = np.sort(rng.uniform(0, 5, n_keys)) + np.arange(n_keys) * 1e-3
    kv = rng.uniform(-1, 1, n_keys)
    bt = np.sort(rng.uniform(-0.5, 5.5, n_bounds)) + np.arange(n_bounds) * 1e-3
    centre, width = rng.uniform(-1, 1, n_bounds), rng.uniform(0, 0.5, n_bounds)
    blo, bhi = centre - width, centre + width
    size = n_keys + n_bounds
    out_py = [0.0] * size, [0.0] * size
    m_py, added_py = _bound_kernel(kt.tolist(), kv.tolist(), bt.tolist(), blo.tolist(), bhi.tolist(),
                                   TOLERANCE, *out_py)
    out_c = np.empty(size), np.empty(size)
    m_c, added_c = compiled(_bound_kernel)(kt, kv, bt, blo, bhi, TOLERANCE, *out_c)
    assert (m_py, added_py) == (m_c, added_c)
    assert np.array_equal(np.array(out_py[0][:m_py]), out_c[0][:m_c])
    assert np.allclose(np.array(out_py[1][:m_py]), out_c[1][:m_c], rtol=0, atol=1e-12)


@given(st.lists(st.integers(2, 15), min_size=1, max_size=4), st.integers(0, 2**32 - 1))
def test_peak_speeds_of_curves_laid_end_to_end_are_each_curves_own(sizes, seed):
    """The contact pass takes every track's peak speeds in one pass over the tracks laid end to
    end; each segment's must be its own curve's `segment_peak_speed`, the joins 0."""
    from lipsync_core.curves import joined_peak_speed

    rng = np.random.default_rng(seed)
    ts, vs = [], []
    for n in sizes:
        ts.append(np.cumsum(rng.uniform(0.01, 0.3, n)))
        vs.append(rng.uniform(-1, 1, n))
    first = np.concatenate([np.arange(n) == 0 for n in sizes])
    peak = joined_peak_speed(np.concatenate(ts), np.concatenate(vs), first)
    edges = np.cumsum([0, *sizes])
    for i, (t, v) in enumerate(zip(ts, vs, strict=True)):
        own = segment_peak_speed(Curve.from_keys(t, v))
        assert np.allclose(peak[edges[i]:edges[i + 1] - 1], own, rtol=1e-9, atol=1e-9)
        if i:
            assert peak[edges[i] - 1] == 0.0
