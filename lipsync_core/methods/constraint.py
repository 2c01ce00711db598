"""The paper's constraint-based solver (Krejsa & Liarokapis, section III), made to end with every
absolute/min/max/range constraint met at its tag time.

Per parameter track:
1. neutral (0) keys where the motion starts and ends (``ramp`` before the first keyframe and after
   the last) and around every pause longer than ``pause_threshold``, then the absolute keys;
2. in time order, each min/max/range keyframe is checked against the curve as it stands and gets
   a key at the broken bound only where it is violated;
3. the paper's single pass can leave a bound that held when checked broken by a later insertion
   (a new key changes its neighbours' tangents), so the whole track is re-checked and keyed until
   no bound is broken; each round keys a tag that had none, so this ends;
4. relative keys at curve(t) + d, in time order, then the re-check again;
5. the max-velocity pass (``paper`` or ``strict``), which may trade constraints for speed: the
   clip's meta says which constraints still hold.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field

import numpy as np

from lipsync_core import rig
from lipsync_core.articulation.tagged import has_expression, rest_given_way
from lipsync_core.clip import Clip
from lipsync_core.constraint_checks import check_constraints
from lipsync_core.constraints import BOUND_KINDS, TOLERANCE, Constraint
from lipsync_core.curves import Curve, evaluate, hermite, tangent_at
from lipsync_core.intervals import held_table
from lipsync_core.jit import compiled, use_compiled
from lipsync_core.methods.options import SolverOptions, split_tracks, start_end_keys
from lipsync_core.methods.velocity import contact_pass_many, paper_pass, strict_pass
from lipsync_core.tags import TagTrack
from lipsync_core.visemes import VisemeSet, default_visemes


@dataclass
class TrackReport:
    """What the solver did on one track."""

    keyframes: int = 0         # constraint keyframes on the track
    keys: int = 0              # keys of the final curve
    neutral_keys: int = 0
    bound_keys: int = 0        # keys inserted for broken min/max/range constraints
    recheck_keys: int = 0      # of those, keys added by the re-check rounds
    recheck_rounds: int = 0
    relative_keys: int = 0
    velocity_keys_moved: int = 0
    velocity_sweeps: int = 0
    required_keys: int = 0     # contact mode: keys holding a requirement
    velocity_exceeded: list = field(default_factory=list)  # contact mode: spans over the limit


def _value_at(kt: list[float], kv: list[float], t: float) -> float:
    """The curve through keys (kt, kv) with the auto tangent rule, at time t (neutral if empty)."""
    n = len(kt)
    if n == 0:
        return 0.0
    i = bisect_right(kt, t) - 1
    if i < 0:
        return kv[0]
    if i >= n - 1:
        return kv[-1]
    return hermite(kt[i], kt[i + 1], kv[i], kv[i + 1], tangent_at(kt, kv, i),
                   tangent_at(kt, kv, i + 1), t)


def _absolute_keys(times: list[float], cons: list[Constraint], duration: float,
                   opts: SolverOptions, inside: list[bool] | None = None
                   ) -> tuple[list[float], list[float], int]:
    """Step 1: neutral keys (start, end, pauses) and absolute keys, in time order. A pause is a
    gap between two keyframes longer than the pause threshold that no held interval spans
    (``inside``: the keyframe closes the interval its predecessor opened): a long sound's own
    constraint is never interrupted by rest keys."""
    kt: list[float] = []
    kv: list[float] = []
    start, end = start_end_keys(times[0], times[-1], duration, opts.ramp)
    neutral = 0
    if start is not None:
        kt.append(start)
        kv.append(0.0)
        neutral += 1
    prev = None
    for k, (t, c) in enumerate(zip(times, cons, strict=True)):
        if prev is not None and t - prev > opts.pause_threshold and not (inside and inside[k]):
            kt += [prev + opts.ramp, t - opts.ramp]
            kv += [0.0, 0.0]
            neutral += 2
        if c.kind == "absolute":
            kt.append(t)
            kv.append(c.lo)
        prev = t
    if end is not None:
        kt.append(end)
        kv.append(0.0)
        neutral += 1
    return kt, kv, neutral


def _bound_kernel(kt, kv, bt, blo, bhi, tol, out_t, out_v):
    """`_bound_pass`'s loop on indexable buffers (lists in Python, arrays compiled: see
    `lipsync_core.jit`); ``out_t``/``out_v`` hold len(kt) + len(bt). Returns (keys, added).
    The tangent rule and the Hermite segment are written out: a compiled kernel calls no
    Python."""
    n, j, m, added = len(kt), 0, 0, 0
    for k in range(len(bt)):
        t, lo, hi = bt[k], blo[k], bhi[k]
        while j < n and kt[j] < t:
            out_t[m], out_v[m] = kt[j], kv[j]
            m += 1
            j += 1
        if m == 0:
            value = kv[j] if j < n else 0.0
        elif j == n:
            value = out_v[m - 1]
        else:
            t1, v1, t2, v2 = out_t[m - 1], out_v[m - 1], kt[j], kv[j]
            h1 = t2 - t1
            s1 = (v2 - v1) / h1
            d1 = 0.0  # the tangent rule (curves.pchip_tangent) at the last key out
            if m > 1:
                h0 = t1 - out_t[m - 2]
                s0 = (v1 - out_v[m - 2]) / h0
                if s0 * s1 > 0.0:
                    w1, w2 = 2.0 * h1 + h0, h1 + 2.0 * h0
                    d1 = (w1 + w2) / (w1 / s0 + w2 / s1)
            d2 = 0.0  # and at the next key in
            if j + 1 < n:
                h2 = kt[j + 1] - t2
                s2 = (kv[j + 1] - v2) / h2
                if s1 * s2 > 0.0:
                    w1, w2 = 2.0 * h2 + h1, h2 + 2.0 * h1
                    d2 = (w1 + w2) / (w1 / s1 + w2 / s2)
            x = (t - t1) / h1
            x2 = x * x
            x3 = x2 * x
            value = ((2 * x3 - 3 * x2 + 1) * v1 + (x3 - 2 * x2 + x) * h1 * d1
                     + (-2 * x3 + 3 * x2) * v2 + (x3 - x2) * h1 * d2)
        if value < lo - tol or value > hi + tol:
            out_t[m] = t
            out_v[m] = lo if value < lo else hi
            m += 1
            added += 1
    while j < n:
        out_t[m], out_v[m] = kt[j], kv[j]
        m += 1
        j += 1
    return m, added


#: Bound keyframes from which the bound pass compiles while numba is not loaded (see
#: `lipsync_core.jit`; Python takes ~2 us a keyframe).
BOUND_COMPILE_FROM = 300_000


def _bound_pass(kt: list[float], kv: list[float], times: list[float], cons: list[Constraint]
                ) -> tuple[list[float], list[float], int]:
    """Step 2: the paper's single pass over min/max/range keyframes in time order.

    All keys after the frontier are absolute ones, so the curve at t depends only on the two keys
    before t and the two after it: each check costs O(1) and insertions are appends.
    """
    bounds = [(t, c.lo, c.hi) for t, c in zip(times, cons, strict=True) if c.kind in BOUND_KINDS]
    size = len(kt) + len(bounds)
    bt, blo, bhi = ([b[0] for b in bounds], [b[1] for b in bounds], [b[2] for b in bounds])
    if use_compiled(size, BOUND_COMPILE_FROM):
        out_t, out_v = np.empty(size), np.empty(size)
        m, added = compiled(_bound_kernel)(np.array(kt, dtype=float), np.array(kv, dtype=float),
                                           np.array(bt, dtype=float), np.array(blo, dtype=float),
                                           np.array(bhi, dtype=float), TOLERANCE, out_t, out_v)
        return out_t[:m].tolist(), out_v[:m].tolist(), added
    out_t, out_v = [0.0] * size, [0.0] * size
    m, added = _bound_kernel(kt, kv, bt, blo, bhi, TOLERANCE, out_t, out_v)
    return out_t[:m], out_v[:m], added


def _recheck(kt: np.ndarray, kv: np.ndarray, bt: np.ndarray, lo: np.ndarray, hi: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Step 3: key every bound broken on the current curve; repeat until none is broken."""
    rounds = added = 0
    while bt.size:
        # A track with no keys yet rests at neutral.
        values = evaluate(Curve.from_keys(kt, kv), bt) if kt.size else np.zeros(bt.size)
        broken = (values < lo - TOLERANCE) | (values > hi + TOLERANCE)
        if not broken.any():
            break
        at = np.searchsorted(kt, bt[broken])
        kt = np.insert(kt, at, bt[broken])
        kv = np.insert(kv, at, np.clip(values[broken], lo[broken], hi[broken]))
        rounds += 1
        added += int(broken.sum())
    return kt, kv, rounds, added


def _required_keys(kt: np.ndarray, kv: np.ndarray, times: list[float], cons: list[Constraint],
                   required: list[bool], lo_p: float, hi_p: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Keys at every required keyframe (a key at the curve's value where there is none, so the
    requirement becomes a bound on a key value) and each key's admissible [lo, hi]."""
    req = [(t, c) for t, c, r in zip(times, cons, required, strict=True) if r and c.kind != "relative"]
    if req:
        rt = np.array([t for t, _ in req])
        at = np.searchsorted(kt, rt)
        # A track whose bounds neutral already meets can reach here with no keys at all.
        have = ((at < len(kt)) & (np.abs(kt[np.minimum(at, len(kt) - 1)] - rt) <= 1e-12)
                if kt.size else np.zeros(rt.size, dtype=bool))
        missing = rt[~have]
        if missing.size:
            values = evaluate(Curve.from_keys(kt, kv), missing) if kt.size else np.zeros(missing.size)
            where = np.searchsorted(kt, missing)
            kt, kv = np.insert(kt, where, missing), np.insert(kv, where, values)
    lo, hi = np.full(len(kt), lo_p), np.full(len(kt), hi_p)
    if req:
        at = np.searchsorted(kt, rt)
        np.maximum.at(lo, at, [c.lo for _, c in req])
        np.minimum.at(hi, at, [c.hi for _, c in req])
    return kt, kv, lo, hi


def solve_track(keyframes: list[tuple[float, Constraint]], duration: float, param: str,
                opts: SolverOptions, max_velocity: float = math.inf,
                required: list[bool] | None = None) -> tuple[Curve, TrackReport]:
    """Solve one parameter track: ``keyframes`` are (time s, constraint) in time order;
    ``required`` flags the ones the contact velocity mode keeps (default: none)."""
    times = [t for t, _ in keyframes]
    return _solve_all({param: (times, [c for _, c in keyframes], required or [False] * len(times),
                               [False] * len(times))}, duration, opts, {param: max_velocity})[param]


#: A contact-mode track waiting for the joint velocity pass: keys, limit, key bounds, report.
_Contact = tuple[np.ndarray, np.ndarray, float, np.ndarray, np.ndarray, TrackReport]


def _track_keys(times: list[float], cons: list[Constraint], duration: float, param: str,
                opts: SolverOptions, max_velocity: float, required: list[bool], inside: list[bool]
                ) -> tuple[np.ndarray, np.ndarray, TrackReport, _Contact | None]:
    """One track's keys through the bound passes and, in paper or strict mode, the velocity
    pass; in contact mode the track is returned for `contact_pass_many` instead."""
    rep = TrackReport(keyframes=len(times))
    lo_p, hi_p = rig.value_range(param)
    kt, kv, rep.neutral_keys = _absolute_keys(times, cons, duration, opts, inside)
    kt, kv, rep.bound_keys = _bound_pass(kt, kv, times, cons)

    bound = np.array([c.is_bound for c in cons], dtype=bool)
    bt = np.array(times)[bound]
    blo = np.array([c.lo for c in cons])[bound]
    bhi = np.array([c.hi for c in cons])[bound]
    ta, va, rounds, added = _recheck(np.array(kt), np.array(kv), bt, blo, bhi)

    relatives = [i for i, c in enumerate(cons) if c.kind == "relative"]
    if relatives:
        lt, lv = ta.tolist(), va.tolist()
        for i in relatives:
            t = times[i]
            value = min(max(_value_at(lt, lv, t) + cons[i].lo, lo_p), hi_p)
            at = bisect_right(lt, t)
            lt.insert(at, t)
            lv.insert(at, value)
        rep.relative_keys = len(relatives)
        ta, va, r2, a2 = _recheck(np.array(lt), np.array(lv), bt, blo, bhi)
        rounds, added = rounds + r2, added + a2
    rep.recheck_rounds, rep.recheck_keys = rounds, added
    rep.bound_keys += added

    contact = None
    if math.isfinite(max_velocity):
        if opts.velocity_mode == "paper":
            va, rep.velocity_keys_moved = paper_pass(ta, va, max_velocity)
            rep.velocity_sweeps = 1
        elif opts.velocity_mode == "strict":
            va, rep.velocity_keys_moved, rep.velocity_sweeps = strict_pass(ta, va, max_velocity)
        else:
            ta, va, klo, khi = _required_keys(ta, va, times, cons, required, lo_p, hi_p)
            rep.required_keys = int(np.count_nonzero((klo > lo_p) | (khi < hi_p)))
            contact = (ta, va, max_velocity, klo, khi, rep)
    return ta, va, rep, contact


def _final_curve(ta: np.ndarray, va: np.ndarray, times: list[float], param: str, rep: TrackReport
                 ) -> tuple[Curve, TrackReport]:
    va = np.clip(va, *rig.value_range(param))
    if not ta.size:  # only bounds that neutral already meets, and no room for start/end keys
        ta, va = np.array([times[0]]), np.zeros(1)
    rep.keys = len(ta)
    return Curve.from_keys(ta, va), rep


def _solve_all(tracks: dict[str, tuple[list[float], list[Constraint], list[bool], list[bool]]],
               duration: float,
               opts: SolverOptions, velocities: dict[str, float]
               ) -> dict[str, tuple[Curve, TrackReport]]:
    """Every track's curve and report; contact-mode tracks share one velocity program."""
    keys, contact = {}, {}
    for param, (times, cons, required, inside) in tracks.items():
        if not times:
            keys[param] = None
            continue
        ta, va, rep, job = _track_keys(times, cons, duration, param, opts, velocities[param], required,
                                       inside)
        keys[param] = (ta, va, rep)
        if job is not None:
            contact[param] = job
    solved = contact_pass_many([job[:5] for job in contact.values()])
    for (param, job), (va, moved, rounds, spans) in zip(contact.items(), solved, strict=True):
        rep = job[5]
        rep.velocity_keys_moved, rep.velocity_sweeps = moved, rounds
        rep.velocity_exceeded = [{"parameter": param, **sp} for sp in spans]
        keys[param] = (job[0], va, rep)
    out = {}
    for param, k in keys.items():
        if k is None:
            out[param] = Curve.from_keys([0.0], [0.0]), TrackReport(keys=1)
        else:
            out[param] = _final_curve(k[0], k[1], tracks[param][0], param, k[2])
    return out


def solve_constraint(tags: TagTrack, visemes: VisemeSet | None = None,
                     options: SolverOptions | None = None) -> Clip:
    """Animate ``tags`` with the constraint method. The clip's ``meta`` holds the options, a
    per-track report (keys inserted, re-check rounds, keys the velocity pass moved) and which
    constraints hold on the final curves."""
    visemes = visemes or default_visemes()
    opts = options or SolverOptions()
    velocities = opts.velocities()
    curves, reports = {}, {}

    held = held_table(tags, visemes, opts.spans)
    # tags with expression aim inside their visemes' bounds; the checks hold the visemes' own
    aim = held
    if has_expression(tags):
        aim = held_table(tags, visemes, opts.spans, expression=True)
        held = held.select(~rest_given_way(tags, held))
    for param, (curve, rep) in _solve_all(split_tracks(tags, visemes, held=aim), tags.duration,
                                          opts, velocities).items():
        curves[param], reports[param] = curve, rep
    check = check_constraints(curves, tags, visemes, held=held)
    velocity_on = any(math.isfinite(v) for v in velocities.values())
    meta = {
        "options": opts.to_meta(),
        "visemes_sha256": visemes.sha256,
        "tracks": {p: {k: v for k, v in vars(r).items() if k != "velocity_exceeded"}
                   for p, r in reports.items()},
        "constraints": check.summary(),
        "velocity": {
            "mode": opts.velocity_mode if velocity_on else "off",
            "keys_moved": sum(r.velocity_keys_moved for r in reports.values()),
            # contact mode: where a requirement needed more speed than the limit allows
            "exceeded": [sp for r in reports.values() for sp in r.velocity_exceeded],
        },
        "recheck": {
            "rounds": max(r.recheck_rounds for r in reports.values()),
            "keys_added": sum(r.recheck_keys for r in reports.values()),
        },
    }
    return Clip("constraint", float(tags.duration), curves, meta)
