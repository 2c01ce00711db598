"""The face around the lips over time: head, brows, blinks, gaze and the emotion's face levels,
as curves of the expression channels (rig version 2).

Each channel is a sum of simple shapes (a nod, a brow raise, a blink, a drift pose, a gaze
shift), each keyed with the kit's no-overshoot tangent rule, sampled at the union of all their
keys and keyed again there: exact at every key, smooth between, never outside the channel's
range. Timing and sizes come from ``data/expression.toml`` (with its sources); randomness from
one seeded generator, so a seed gives one clip. Times in seconds, rotations in degrees.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources

import numpy as np

from lipsync_core import rig
from lipsync_core.articulation.emotion import emotion_per_tag, emotions
from lipsync_core.curves import Curve, evaluate
from lipsync_core.expressive.prosody import Nucleus, phrases
from lipsync_core.expressive.style import Style

#: Visemes whose lip contact a blink must not coincide with: the viewer judges the seal of
#: P/B/M and the lip-teeth contact of F/V, and a blink pulls the eye away from them.
CONTACT_VISEMES = ("PP", "FF")
#: Time an emotion's face takes to change (s).
EMOTION_EASE = 0.3
#: Spacing of the grid the summed channels are also keyed on (s), so slow shapes stay smooth.
GRID = 0.1


@lru_cache(maxsize=1)
def config() -> dict:
    return tomllib.loads(resources.files("lipsync_core").joinpath("data/expression.toml").read_text())


@dataclass
class _Channel:
    """Shapes to be summed: each (key times, key values)."""

    parts: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    bumps: list[tuple[float, float, float, float, float]] = field(default_factory=list)

    def add(self, t, v) -> None:
        t, v = np.asarray(t, dtype=float), np.asarray(v, dtype=float)
        order = np.argsort(t, kind="stable")
        t, v = t[order], v[order]
        keep = np.concatenate([[True], np.diff(t) > 1e-6])
        self.parts.append((t[keep], v[keep]))

    def curve(self, name: str, duration: float) -> Curve:
        grid = np.arange(0.0, duration + GRID / 2, GRID)
        bump_keys = np.array(self.bumps, dtype=float).reshape(-1, 5)[:, :4].ravel()
        times = np.unique(np.concatenate([grid, [duration], bump_keys] + [p[0] for p in self.parts]))
        times = times[(times >= 0) & (times <= duration)]
        total = np.zeros(len(times))
        for t0, t1, t2, t3, size in self.bumps:
            # keys (0, size, size, 0) get zero tangents from the tangent rule: smoothsteps
            a, b, c, d = np.searchsorted(times, [t0, t1, t2, t3])
            x = (times[a:b] - t0) / max(t1 - t0, 1e-9)
            total[a:b] += size * x * x * (3 - 2 * x)
            total[b:c] += size
            x = (times[c:d] - t2) / max(t3 - t2, 1e-9)
            total[c:d] += size * (1 - x * x * (3 - 2 * x))
        for t, v in self.parts:
            if len(t) == 1:
                total += v[0]
                continue
            # a shape holds its end values outside its keys: evaluate only inside them
            a, b = np.searchsorted(times, [t[0], t[-1]])
            total[:a] += v[0]
            total[b:] += v[-1]
            total[a:b] += evaluate(Curve.from_keys(t, v), times[a:b])
        lo, hi = rig.value_range(name)
        return Curve.from_keys(times, np.clip(total, lo, hi))


def _bump(ch: _Channel, start: float, peak: float, hold: float, end: float, size: float) -> None:
    """A rise from 0 to ``size`` over [start, peak], held to ``hold``, back to 0 at ``end``."""
    ch.bumps.append((start, peak, max(hold, peak), max(end, hold, peak), size))


def _lerp(pair, x: float) -> float:
    return float(pair[0] + (pair[1] - pair[0]) * min(max(x, 0.0), 1.0))


def _contact_spans(tags) -> list[tuple[float, float]]:
    from lipsync_core.intervals import sound_interval  # off start-up: 36 ms

    return [sound_interval(tags, i) for i, t in enumerate(tags.tags) if t.viseme in CONTACT_VISEMES]


def _blinks(tags, duration: float, spans, rng, cfg) -> list[float]:
    """Blink onsets (s): phrase ends, and a renewal process making up the rest of the
    conversational rate, kept `min_gap` apart and moved off the lip contacts (dropped if no room
    within 0.5 s)."""
    minutes = max(duration, 1e-9) / 60.0
    at_ends = cfg["phrase_end_probability"] * len(spans) / minutes
    mean = 60.0 / max(cfg["rate_per_min"] - at_ends, cfg["rate_per_min"] / 3)
    sigma = cfg["interval_sigma"]
    mu = np.log(mean) - sigma ** 2 / 2  # a log-normal with that mean
    out, t = [], float(rng.uniform(0.2, mean))
    while t < duration:
        out.append(t)
        t += float(rng.lognormal(mu, sigma))
    for _, end in spans:
        if rng.random() < cfg["phrase_end_probability"]:
            out.append(end + float(rng.uniform(0.0, 0.15)))
    out.sort()
    contacts = np.array(_contact_spans(tags), dtype=float).reshape(-1, 2)
    starts = contacts[:, 0]
    shut = cfg["close"] + cfg["closed"] + cfg["open"] / 2  # the lids more than half closed

    def over_contact(b: float) -> bool:
        k = int(np.searchsorted(starts, b + shut))  # contacts starting before the lids open
        near = contacts[max(0, k - 3):k]  # sounds do not overlap: the last few are enough
        return bool(np.any(near[:, 1] > b))

    kept: list[float] = []
    for b in out:
        for _ in range(50):  # move later in 10 ms steps until the lids are open at every contact
            if not over_contact(b):
                break
            b += 0.01
        else:
            continue
        total = cfg["close"] + cfg["closed"] + cfg["open"]
        if b + total <= duration and (not kept or b - kept[-1] >= cfg["min_gap"]):
            kept.append(b)
    return kept


def _gaze_targets(spans, duration: float, rng, cfg, listener: tuple[float, float], motion: float
                  ) -> list[tuple[float, float, float]]:
    """(time, yaw, pitch) gaze directions (degrees) to shift to: the listener, away at some
    phrase starts and back, and microsaccades around each fixation."""
    targets = [(0.0, *listener)]
    for start, end in spans:
        if rng.random() < cfg["aversion_probability"]:
            side = 1.0 if rng.random() < 0.5 else -1.0
            yaw = listener[0] + side * float(rng.uniform(*cfg["aversion_yaw"])) * motion
            pitch = listener[1] + float(rng.uniform(*cfg["aversion_pitch"])) * motion
            back = min(start + float(rng.uniform(*cfg["aversion_seconds"])), max(start, end - 0.2))
            targets += [(max(start - 0.05, 0.0), yaw, pitch), (back, *listener)]
    targets.sort()
    out = []
    for k, (t, yaw, pitch) in enumerate(targets):
        out.append((t, yaw, pitch))
        nxt = targets[k + 1][0] if k + 1 < len(targets) else duration
        m = t + float(rng.exponential(1.0 / cfg["microsaccade_rate"]))
        while m < nxt - 0.1:
            a = float(rng.uniform(0, 2 * np.pi))
            r = cfg["microsaccade_degrees"]
            out.append((m, yaw + r * np.cos(a), pitch + r * np.sin(a)))
            m += float(rng.exponential(1.0 / cfg["microsaccade_rate"]))
    return out


def expression_curves(tags, nuclei: list[Nucleus] | None, style: Style, seed: int = 0,
                      listener: tuple[float, float] = (0.0, 0.0)) -> tuple[dict[str, Curve], dict]:
    """Curves of every expression channel for ``tags`` (a `TagTrack`): with ``nuclei`` (the
    voice's prosody) nods, brow raises and pitch-following on accents; always blinks, gaze
    toward ``listener`` (yaw, pitch in degrees, seen from the character; + left, + down) with
    aversions and microsaccades, a drifting head that settles at pauses, and the face of the
    emotions the tags name. Returns the curves and a summary (counts, for the clip's meta).
    The random parts draw from one generator in a fixed order (drift, accents, gaze, blinks),
    so a seed gives the same clip."""
    cfg = config()
    rng = np.random.default_rng(seed)
    duration = float(tags.duration)
    spans = phrases(tags)
    ch = {name: _Channel() for name in rig.EXPRESSION}
    motion = style.motion
    summary: dict = {"seed": seed, "style": style.name}
    _head_drift(ch, spans, duration, rng, cfg["head"], motion)
    nods, raises = _accents(ch, nuclei, rng, cfg["head"], cfg["brows"], motion)
    summary.update(nods=nods, brow_raises=raises)
    _emotion_faces(ch, tags, duration)
    head, eye_pitch, grid, shifts = _gaze(ch, spans, duration, rng, cfg["gaze"], listener, motion)
    summary["gaze_shifts"] = shifts
    bl = cfg["blinks"]
    onsets = _blinks(tags, duration, spans, rng, bl)
    for t in onsets:
        _bump(ch["blink"], t, t + bl["close"], t + bl["close"] + bl["closed"],
              t + bl["close"] + bl["closed"] + bl["open"], 1.0)
    # the lids follow the eyes down
    ch["blink"].add(grid, np.maximum(eye_pitch, 0.0) * cfg["gaze"]["lid_per_degree_down"])
    summary.update(blinks=len(onsets),
                   blink_seconds=bl["close"] + bl["closed"] + bl["open"])
    out = {name: head[name] if name in head else ch[name].curve(name, duration)
           for name in rig.EXPRESSION}
    return out, summary


def _head_drift(ch: dict, spans, duration: float, rng, h: dict, motion: float) -> None:
    """The head's slow drift (less in pauses), settling at each pause of 0.3 s or more."""
    span_starts = np.array([a for a, _ in spans])
    for name, size in h["drift"].items():
        t, keys, vals = 0.0, [], []
        while t <= duration:
            k = int(np.searchsorted(span_starts, t, side="right")) - 1
            speaking = k >= 0 and t <= spans[k][1]
            keys.append(t)
            vals.append(float(rng.normal(0.0, size * motion)) * (1.0 if speaking else 0.5))
            t += float(rng.uniform(*h["drift_seconds"]))
        keys.append(duration)
        vals.append(0.0)
        ch[name].add(keys, vals)
    for (_, end), nxt in zip(spans, [s[0] for s in spans[1:]] + [duration], strict=False):
        if nxt - end >= 0.3:
            _bump(ch["head_pitch"], end, end + 0.15, max(end + 0.15, nxt - 0.2), nxt,
                  h["settle_degrees"] * motion)


def _accents(ch: dict, nuclei: list[Nucleus] | None, rng, h: dict, b: dict,
             motion: float) -> tuple[int, int]:
    """Nods and brow raises on the voice's accents, the head following its pitch, and the brows
    up on a phrase's final rise; returns (nods, brow raises)."""
    nods = raises = 0
    for n in nuclei or []:
        if not n.accent:
            continue
        size = _lerp(h["nod_degrees"], n.strength) * motion
        _bump(ch["head_pitch"], n.start - h["nod_lead"], n.start, n.start,
              n.start + h["nod_release"], size)
        nods += 1
        if rng.random() < b["accent_probability"]:
            lift = _lerp(b["raise"], n.strength) * motion
            for name, share in (("brow_inner_up", 1.0), ("brow_outer_up", 0.8)):
                _bump(ch[name], n.start - b["lead"], n.start, n.start + b["hold"],
                      n.start + b["hold"] + b["release"], lift * share)
            raises += 1
    if nuclei:
        voiced = [n for n in nuclei if np.isfinite(n.pitch)]
        if len(voiced) > 1:
            ch["head_pitch"].add([n.start for n in voiced],
                                 [-h["pitch_follow"] * n.pitch * motion for n in voiced])
        for k in sorted({n.phrase for n in voiced}):
            own = [n for n in voiced if n.phrase == k]
            if len(own) >= 2 and own[-1].pitch - np.mean([n.pitch for n in own[:-1]]) >= b["question_rise"]:
                last = own[-1]
                for name in ("brow_inner_up", "brow_outer_up"):
                    _bump(ch[name], last.start - b["lead"], last.start, last.end,
                          last.end + b["release"], b["question_raise"] * motion)
                raises += 1
    return nods, raises


def _emotion_faces(ch: dict, tags, duration: float) -> None:
    """The emotions' face and posture, eased in and out where they change."""
    levels = emotion_per_tag(tags)
    table = emotions()
    changes = [(tags.tags[i].time, *lv) for i, lv in enumerate(levels)
               if lv != (levels[i - 1] if i else ("neutral", 0.0))]
    for name in rig.EXPRESSION:
        keys, vals, prev = [0.0], [0.0], 0.0
        for time, emo, level in changes:
            e = table[emo]
            value = level * (e.face.get(name, 0.0) + e.head.get(name, 0.0))
            if abs(value - prev) > 1e-9:
                keys += [max(time - EMOTION_EASE / 2, keys[-1] + 1e-3), time + EMOTION_EASE / 2]
                vals += [prev, value]
                prev = value
        if len(keys) > 1:
            keys.append(max(duration, keys[-1] + 1e-3))
            vals.append(prev)
            ch[name].add(keys, vals)


def _gaze(ch: dict, spans, duration: float, rng, g: dict, listener: tuple[float, float],
          motion: float) -> tuple[dict[str, Curve], np.ndarray, np.ndarray, int]:
    """The eyes' channels: eye-in-head is the gaze direction less the head's turn (the eyes keep
    their target while the head moves), saccades between targets. Returns the head's curves,
    the eyes' pitch on ``grid`` (s), the grid, and the number of gaze shifts."""
    head = {name: ch[name].curve(name, duration) for name in ("head_yaw", "head_pitch")}
    targets = _gaze_targets(spans, duration, rng, g, listener, motion)
    gt, gy, gp = [0.0], [targets[0][1]], [targets[0][2]]
    for t, yaw, pitch in targets[1:]:
        amp = float(np.hypot(yaw - gy[-1], pitch - gp[-1]))
        dur = g["saccade_base"] + g["saccade_per_degree"] * amp
        if t <= gt[-1] + 1e-3 or t + dur >= duration:
            continue
        gt += [t, t + dur]
        gy += [gy[-1], yaw]
        gp += [gp[-1], pitch]
    gt.append(duration)
    gy.append(gy[-1])
    gp.append(gp[-1])
    grid = np.unique(np.concatenate([np.arange(0.0, duration, GRID), gt]))
    yaw_c, pitch_c = Curve.from_keys(gt, gy), Curve.from_keys(gt, gp)
    ch["eye_yaw"].add(grid, evaluate(yaw_c, grid) - evaluate(head["head_yaw"], grid))
    eye_pitch = evaluate(pitch_c, grid) - evaluate(head["head_pitch"], grid)
    ch["eye_pitch"].add(grid, eye_pitch)
    return head, eye_pitch, grid, sum(1 for t in targets if t[0] > 0)
