"""Articulation effort: where inside each of a viseme's bounds the mouth goes (JALI's jaw and lip
axes on our constraints).

A constraint is an admissible interval; the paper's solver keys a broken bound at the bound, the
least travel that meets it. Effort picks a sub-interval instead (``rig.toml`` [effort]): for a
bound away from neutral, e > 0 lifts the near end toward the far end by ``e * reach`` of the
width, e < 0 pulls the far end toward the near one by ``|e|`` of it. The sub-interval lies inside
the constraint, so whatever the effort every constraint of the viseme still holds: a seal stays
a seal, a tuck a tuck. Effort 0 is the constraint itself (today's clip, exactly).
"""

from __future__ import annotations

from lipsync_core import rig
from lipsync_core.constraints import Constraint

_ROOM_KINDS = ("min", "max", "range")


def effective(constraint: Constraint, param: str, effort: float) -> Constraint:
    """``constraint`` on ``param`` narrowed by ``effort`` in [-1, 1] (the parameter's axis value);
    the same object where effort is 0, the parameter follows no axis, or there is no room. The
    kind is kept, with both ends finite: a min's pose value (`Constraint.pose_value`) is then
    the lifted near end."""
    if effort == 0.0 or constraint.kind not in _ROOM_KINDS or param not in rig.EFFORT_AXIS:
        return constraint
    rl, rh = rig.value_range(param)
    a, b = max(constraint.lo, rl), min(constraint.hi, rh)
    if a >= 0.0:
        near, far = a, b
    elif b <= 0.0:
        near, far = b, a
    else:  # the interval holds neutral: "stay near rest", no direction to reach in
        return constraint
    if effort > 0:
        near = near + effort * rig.EFFORT_REACH * (far - near)
    else:
        far = far + effort * (far - near)
    # the kind stays: a full-pose method still takes a min's or max's bound (now the near end)
    return Constraint(constraint.kind, min(near, far), max(near, far))


def axis_effort(articulation: tuple[float, float] | None, param: str) -> float:
    """The effort a tag's ``articulation`` (jaw, lip) gives ``param`` (0 on no axis)."""
    if articulation is None or param not in rig.EFFORT_AXIS:
        return 0.0
    return float(articulation[rig.EFFORT_AXIS[param]])
