"""Which constraints a clip meets over their intervals (used by the solver's report and the metrics)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lipsync_core import rig
from lipsync_core.constraints import TOLERANCE
from lipsync_core.curves import Curve, range_over_many
from lipsync_core.intervals import HeldTable, held_table
from lipsync_core.tags import TagTrack
from lipsync_core.visemes import VisemeSet


@dataclass(frozen=True)
class ConstraintCheck:
    """The absolute/min/max/range constraints of a tag track evaluated on curves."""

    param: np.ndarray      # parameter name per constraint
    time: np.ndarray       # start of the interval it holds over (s; the tag time for a span of 0)
    end: np.ndarray        # end of that interval (s; = time for an instant)
    viseme: np.ndarray     # the tag's viseme
    kind: np.ndarray       # absolute | min | max | range
    value: np.ndarray      # the curve's value furthest outside the admissible interval over it
    violation: np.ndarray  # distance outside the admissible interval (0 = met), worst over it
    required: np.ndarray   # a requirement of the contact velocity mode

    @property
    def checked(self) -> int:
        return len(self.violation)

    @property
    def violated(self) -> np.ndarray:
        return self.violation > TOLERANCE

    def summary(self, limit: int = 10) -> dict:
        """JSON-ready counts, the requirements (seals, lip-teeth contacts, openings: the
        visemes' ``requires``) apart from the other constraints (which a velocity limit may
        trade), the largest violation and the first ``limit`` violations."""
        bad = np.flatnonzero(self.violated)
        req, ok = self.required, ~self.violated
        return {
            "checked": self.checked,
            "met": int(self.checked - bad.size),
            "requirements": {"checked": int(req.sum()), "met": int((req & ok).sum())},
            "others": {"checked": int((~req).sum()), "met": int((~req & ok).sum())},
            "violated": int(bad.size),
            "max_violation": float(self.violation.max()) if self.checked else 0.0,
            "all_met": bool(bad.size == 0),
            "over_intervals": int(np.count_nonzero(self.end > self.time)),
            "violations": [
                {"time": float(self.time[i]), "end": float(self.end[i]), "viseme": str(self.viseme[i]),
                 "parameter": str(self.param[i]), "kind": str(self.kind[i]),
                 "value": float(self.value[i]), "violation": float(self.violation[i])}
                for i in bad[:limit]
            ],
        }


def check_constraints(curves: dict[str, Curve], tags: TagTrack, visemes: VisemeSet,
                      spans: bool = True, held: HeldTable | None = None) -> ConstraintCheck:
    """Evaluate every absolute/min/max/range constraint of ``tags`` on ``curves`` over the
    interval it holds (its viseme's span of the tag's sound; the tag time for a span of 0),
    exactly: the worst value over the interval is at its ends, its keys or its turning points.
    With ``spans`` False each is checked at its tag time only (the paper's reading). Relative
    constraints are left out: they constrain a change, met by construction of a key. ``held``:
    `held_table` of the tags, if already made."""
    h = held if held is not None else held_table(tags, visemes, spans)
    keep = h.kind != "relative"
    param, time, end = h.param[keep], h.start[keep], h.end[keep]
    lo, hi = h.lo[keep], h.hi[keep]
    names = [name for name in rig.PARAMETERS if name in curves]
    which = {name: k for k, name in enumerate(names)}
    track = np.array([which[p] for p in param.tolist()], dtype=int)
    low, high = range_over_many([curves[name] for name in names], track, time, end)
    under, over = lo - low, high - hi
    value = np.where(under >= over, low, high)
    violation = np.maximum(np.maximum(under, over), 0.0)
    return ConstraintCheck(param, time, end, h.viseme[keep], h.kind[keep], value, violation,
                           h.required[keep])
