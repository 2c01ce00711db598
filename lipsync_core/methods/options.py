"""Options shared by the lip-sync methods, and the per-parameter split of constraint tracks."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field

import numpy as np

from lipsync_core import rig
from lipsync_core.constraints import Constraint
from lipsync_core.intervals import PAUSE_GAP, HeldTable, held_table
from lipsync_core.tags import MIN_GAP, TagTrack
from lipsync_core.visemes import VisemeSet

VELOCITY_MODES = ("contact", "paper", "strict")


@dataclass(frozen=True)
class SolverOptions:
    """Settings of the methods (seconds, fractions of full travel per second).

    pause_threshold: a gap between two keyframes of one track longer than this (s) gets neutral
        keys, so the articulator returns to rest in pauses.
    ramp: how long (s) before a track's first constraint its motion starts, and after its last it
        ends; also where the neutral keys of a pause go (this far from the constraints around it).
    max_velocity: the max articulator speed, one number for every parameter or a mapping
        parameter -> speed (missing ones: ``math.inf``). ``inf`` switches the velocity pass off.
        Used by ``constraint`` only (the baseline has no velocity pass).
    velocity_mode: ``contact`` (the default) keeps every requirement (seals, lip-teeth contacts,
        vowel openings: the visemes' ``requires``) and spends the speed limit on everything
        else, by the smallest change to the key values; ``paper`` is the exact pass of the
        paper's Fig. 5 (key-to-key slopes); ``strict`` guarantees |curve'(t)| <= max velocity at
        every t of the final curve, whatever it costs.
    spans: each constraint holds over its viseme's span of the tag's sound (``visemes.toml``);
        False: at the tag's instant only, the paper's reading (for its replication).
    dominance: parameters of the dominance model (see `lipsync_core.methods.dominance`).
    """

    pause_threshold: float = PAUSE_GAP
    ramp: float = 0.2
    max_velocity: float | Mapping[str, float] = math.inf
    velocity_mode: str = "contact"
    spans: bool = True
    dominance: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self):
        if not (self.ramp > 0 and math.isfinite(self.ramp)):
            raise ValueError(f"ramp must be a positive number of seconds, got {self.ramp}")
        if not self.pause_threshold >= 2 * self.ramp:
            raise ValueError(f"pause_threshold ({self.pause_threshold} s) must be at least twice "
                             f"the ramp ({self.ramp} s) so a pause's neutral keys do not cross")
        if self.velocity_mode not in VELOCITY_MODES:
            raise ValueError(f"velocity_mode must be one of {VELOCITY_MODES}, "
                             f"got {self.velocity_mode!r}")
        for name, v in self.velocities().items():
            if not v > 0:
                raise ValueError(f"max velocity for {name} must be > 0 (or inf), got {v}")

    def velocities(self) -> dict[str, float]:
        """Max velocity per parameter (units per second; inf = unlimited)."""
        if isinstance(self.max_velocity, Mapping):
            unknown = set(self.max_velocity) - set(rig.PARAMETERS)
            if unknown:
                raise ValueError(f"max velocity for unknown parameter(s) {sorted(unknown)}")
            return {p: float(self.max_velocity.get(p, math.inf)) for p in rig.PARAMETERS}
        return dict.fromkeys(rig.PARAMETERS, float(self.max_velocity))

    def to_meta(self) -> dict:
        d = asdict(self)
        d["max_velocity"] = {p: (v if math.isfinite(v) else "inf")
                             for p, v in self.velocities().items()}
        d["dominance"] = dict(self.dominance)
        return d


def split_tracks(tags: TagTrack, visemes: VisemeSet, spans: bool = True,
                 held: HeldTable | None = None
                 ) -> dict[str, tuple[list[float], list[Constraint], list[bool], list[bool]]]:
    """The paper's first step: one keyframe track per parameter, holding only the tags whose
    viseme constrains that parameter, as parallel lists (times in s, constraints, required, and
    whether the keyframe closes an interval the one before it opened) in time order. A
    constraint held over an interval (its viseme's ``span``) is a keyframe at each end: the
    tangent rule's segments are monotone, so a bound met at both ends, with no key between,
    holds all the way (a pause's rest keys never go between them). ``held``: `held_table` of the
    tags, if already made."""
    h = held if held is not None else held_table(tags, visemes, spans)
    tracks = {}
    for p in rig.PARAMETERS:
        sel = np.flatnonzero(h.param == p)
        two = h.end[sel] > h.start[sel]
        # each row's start, then its end where it has one: still in time order
        rows = np.repeat(sel, np.where(two, 2, 1))
        first = np.ones(len(rows), dtype=bool)
        first[1:] = rows[1:] != rows[:-1]
        times = np.where(first, h.start[rows], h.end[rows])
        tracks[p] = (times.tolist(), h.constraint[rows].tolist(), h.required[rows].tolist(),
                     (~first).tolist())
    return tracks


def start_end_keys(first: float, last: float, duration: float, ramp: float
                   ) -> tuple[float | None, float | None]:
    """Times of the neutral keys where a track's motion starts (``ramp`` before its first
    keyframe, not before 0) and ends (``ramp`` after its last, not after the duration).
    None where that would fall within `MIN_GAP` of the keyframe itself."""
    start = max(0.0, first - ramp)
    end = min(max(duration, last), last + ramp)
    return (start if first - start >= MIN_GAP else None), (end if end - last >= MIN_GAP else None)
