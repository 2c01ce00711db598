"""Which constraints a clip meets at its tag times (used by the solver's report and the metrics)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lipsync_core import rig
from lipsync_core.constraints import TOLERANCE
from lipsync_core.curves import Curve, evaluate
from lipsync_core.tags import TagTrack
from lipsync_core.visemes import VisemeSet


@dataclass(frozen=True)
class ConstraintCheck:
    """The absolute/min/max/range constraints of a tag track evaluated on curves."""

    param: np.ndarray      # parameter name per constraint
    time: np.ndarray       # tag time (s)
    viseme: np.ndarray     # the tag's viseme
    kind: np.ndarray       # absolute | min | max | range
    value: np.ndarray      # curve value at the tag time
    violation: np.ndarray  # distance outside the admissible interval (0 = met)

    @property
    def checked(self) -> int:
        return len(self.violation)

    @property
    def violated(self) -> np.ndarray:
        return self.violation > TOLERANCE

    def summary(self, limit: int = 10) -> dict:
        """JSON-ready counts, the largest violation and the first ``limit`` violations."""
        bad = np.flatnonzero(self.violated)
        return {
            "checked": self.checked,
            "met": int(self.checked - bad.size),
            "violated": int(bad.size),
            "max_violation": float(self.violation.max()) if self.checked else 0.0,
            "all_met": bool(bad.size == 0),
            "violations": [
                {"time": float(self.time[i]), "viseme": str(self.viseme[i]),
                 "parameter": str(self.param[i]), "kind": str(self.kind[i]),
                 "value": float(self.value[i]), "violation": float(self.violation[i])}
                for i in bad[:limit]
            ],
        }


def check_constraints(curves: dict[str, Curve], tags: TagTrack, visemes: VisemeSet
                      ) -> ConstraintCheck:
    """Evaluate every absolute/min/max/range constraint of ``tags`` on ``curves`` at its tag time.
    Relative constraints are left out: they constrain a change, met by construction of a key."""
    cols: dict[str, list] = {k: [] for k in ("param", "time", "viseme", "kind", "lo", "hi")}
    for tag in tags.tags:
        for param, c in visemes[tag.viseme].constraints.items():
            if c.kind == "relative":
                continue
            cols["param"].append(param)
            cols["time"].append(tag.time)
            cols["viseme"].append(tag.viseme)
            cols["kind"].append(c.kind)
            cols["lo"].append(c.lo)
            cols["hi"].append(c.hi)
    param = np.array(cols["param"], dtype=object)
    time = np.array(cols["time"], dtype=float)
    lo = np.array(cols["lo"], dtype=float)
    hi = np.array(cols["hi"], dtype=float)
    value = np.zeros(len(time))
    for name in rig.PARAMETERS:
        sel = param == name
        if sel.any():
            value[sel] = evaluate(curves[name], time[sel])
    violation = np.maximum(np.maximum(lo - value, value - hi), 0.0)
    return ConstraintCheck(param, time, np.array(cols["viseme"], dtype=object),
                           np.array(cols["kind"], dtype=object), value, violation)
