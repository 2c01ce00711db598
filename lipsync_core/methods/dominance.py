"""Cohen & Massaro's co-articulation model: negative-exponential dominance functions.

Every tag s has, per parameter p, a target T (the same full pose as the baseline) and a dominance
D(t) = alpha * exp(-theta * |t - t_s|), with theta = ``theta_anticipation`` before the tag and
``theta_carryover`` after it (exponent c = 1, the negative exponential). The parameter's value is
the dominance-weighted mean of the targets, sum(D * T) / sum(D). The dominance magnitude follows
the constraint: ``alpha_absolute`` for an absolute constraint (bilabial closure dominates),
``alpha_bound`` for min/max/range, ``alpha_relative`` for relative, and ``alpha_free`` with a
neutral target where the viseme leaves the parameter free. Virtual rest segments (target 0,
alpha 1) sit where the constraint method starts and ends its motion.

The model is C0 but not C1 at each tag (the exponential's kink, the criticism of King & Parent).
The clip keeps that: keys at every tag carry distinct left and right derivatives, and keys every
1 / ``key_rate`` s in between carry the exact derivative, so the Hermite curve follows the model.
"""

from __future__ import annotations

import math

import numpy as np

from lipsync_core import rig
from lipsync_core.clip import Clip
from lipsync_core.curves import Curve
from lipsync_core.methods.baseline import poses
from lipsync_core.methods.options import SolverOptions, start_end_keys
from lipsync_core.tags import MIN_GAP, TagTrack
from lipsync_core.visemes import VisemeSet, default_visemes

DEFAULTS = {
    "alpha_absolute": 1.0,
    "alpha_bound": 0.6,
    "alpha_relative": 0.3,
    "alpha_free": 0.05,
    "theta_anticipation": 18.0,  # per second
    "theta_carryover": 22.0,     # per second
    "key_rate": 50.0,            # keys per second between tags
    "cutoff": 1e-6,              # dominance ignored below this fraction of alpha
}

_ALPHA_KEY = {"absolute": "alpha_absolute", "min": "alpha_bound", "max": "alpha_bound",
              "range": "alpha_bound", "relative": "alpha_relative"}


def dominance_settings(overrides: dict | None = None) -> dict[str, float]:
    """The model's settings: `DEFAULTS` with ``overrides`` (unknown names are errors)."""
    overrides = dict(overrides or {})
    unknown = set(overrides) - set(DEFAULTS)
    if unknown:
        raise ValueError(f"unknown dominance setting(s) {sorted(unknown)} "
                         f"(expected {', '.join(DEFAULTS)})")
    s = {**DEFAULTS, **{k: float(v) for k, v in overrides.items()}}
    for k, v in s.items():
        if not (v > 0 and math.isfinite(v)):
            raise ValueError(f"dominance setting {k} must be a positive number, got {v}")
    return s


def _segments(tags: TagTrack, visemes: VisemeSet, opts: SolverOptions, s: dict):
    """Centres (s), dominance magnitudes (n x P) and targets (n x P), rest segments included."""
    times = np.array(tags.times)
    pose = poses(tags, visemes)
    targets = np.column_stack([pose[p] for p in rig.PARAMETERS])
    alpha = np.full(targets.shape, s["alpha_free"])
    for i, tag in enumerate(tags.tags):
        for j, p in enumerate(rig.PARAMETERS):
            c = visemes[tag.viseme].constraints.get(p)
            if c is not None:
                alpha[i, j] = s[_ALPHA_KEY[c.kind]]
    start, end = start_end_keys(times[0], times[-1], tags.duration, opts.ramp)
    rest_t = [t for t in (start, end) if t is not None]
    if rest_t:
        times = np.concatenate([times, rest_t])
        targets = np.vstack([targets, np.zeros((len(rest_t), targets.shape[1]))])
        alpha = np.vstack([alpha, np.ones((len(rest_t), alpha.shape[1]))])
        order = np.argsort(times, kind="stable")
        times, targets, alpha = times[order], targets[order], alpha[order]
    return times, alpha, targets


def _distance_to_nearest(x: np.ndarray, sorted_points: np.ndarray) -> np.ndarray:
    """Distance from each x to the nearest of ``sorted_points`` (s)."""
    i = np.searchsorted(sorted_points, x)
    left = sorted_points[np.clip(i - 1, 0, len(sorted_points) - 1)]
    right = sorted_points[np.clip(i, 0, len(sorted_points) - 1)]
    return np.minimum(np.abs(x - left), np.abs(right - x))


def solve_dominance(tags: TagTrack, visemes: VisemeSet | None = None,
                    options: SolverOptions | None = None) -> Clip:
    """Animate ``tags`` with the Cohen-Massaro dominance model."""
    visemes = visemes or default_visemes()
    opts = options or SolverOptions()
    s = dominance_settings(dict(opts.dominance))
    centres, alpha, targets = _segments(tags, visemes, opts, s)
    th_a, th_c = s["theta_anticipation"], s["theta_carryover"]

    t0, t1 = centres[0], centres[-1]
    grid = t0 + np.arange(int(math.floor((t1 - t0) * s["key_rate"])) + 1) / s["key_rate"]
    # Grid keys closer than MIN_GAP to a tag would make needlessly short segments.
    keys = np.union1d(grid[_distance_to_nearest(grid, centres) >= MIN_GAP], centres)
    n, m = len(keys), targets.shape[1]
    sd = np.zeros((n, m))   # sum D
    sdt = np.zeros((n, m))  # sum D T
    sdp = np.zeros((n, m))  # sum dD/dt (right-sided)
    sdpt = np.zeros((n, m))
    reach_a = math.log(1.0 / s["cutoff"]) / th_a
    reach_c = math.log(1.0 / s["cutoff"]) / th_c
    lo = np.searchsorted(keys, centres - reach_a, side="left")
    hi = np.searchsorted(keys, centres + reach_c, side="right")
    for k in range(len(centres)):
        tau = keys[lo[k]:hi[k]] - centres[k]
        before = tau < 0
        theta = np.where(before, th_a, th_c)
        decay = np.exp(-theta * np.abs(tau))[:, None]
        d = alpha[k] * decay
        dp = np.where(before, th_a, -th_c)[:, None] * d
        sd[lo[k]:hi[k]] += d
        sdt[lo[k]:hi[k]] += d * targets[k]
        sdp[lo[k]:hi[k]] += dp
        sdpt[lo[k]:hi[k]] += dp * targets[k]

    value = sdt / sd
    out_tan = (sdpt * sd - sdt * sdp) / (sd * sd)
    # Left-sided derivative at a tag's own time: its dominance rises at +theta_a instead of
    # falling at -theta_c there; every other segment's term is the same on both sides.
    at = np.searchsorted(keys, centres)
    jump = (th_a + th_c) * alpha
    sdp_l = sdp.copy()
    sdpt_l = sdpt.copy()
    np.add.at(sdp_l, at, jump)
    np.add.at(sdpt_l, at, jump * targets)
    in_tan = (sdpt_l * sd - sdt * sdp_l) / (sd * sd)
    in_tan[0] = 0.0
    out_tan[-1] = 0.0

    curves = {}
    for j, p in enumerate(rig.PARAMETERS):
        lo_p, hi_p = rig.value_range(p)
        curves[p] = Curve(keys.copy(), np.clip(value[:, j], lo_p, hi_p), in_tan[:, j].copy(),
                          out_tan[:, j].copy())
    meta = {"options": {"ramp": opts.ramp, "dominance": s}, "visemes_sha256": visemes.sha256}
    return Clip("dominance", float(tags.duration), curves, meta)
