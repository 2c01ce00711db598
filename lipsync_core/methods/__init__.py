"""Lip-sync methods: each turns a `TagTrack` into a `Clip` with the same inputs and outputs.

- ``constraint``: the paper's constraint solver (`lipsync_core.methods.constraint`).
- ``baseline``: interpolation between full viseme poses, the traditional method.
- ``dominance``: Cohen & Massaro's dominance-function co-articulation model.
"""

from __future__ import annotations

from lipsync_core.clip import Clip
from lipsync_core.methods.baseline import solve_baseline
from lipsync_core.methods.constraint import solve_constraint
from lipsync_core.methods.dominance import solve_dominance
from lipsync_core.methods.options import SolverOptions
from lipsync_core.tags import TagTrack
from lipsync_core.visemes import VisemeSet

METHODS = ("constraint", "baseline", "dominance")


def animate(tags: TagTrack, method: str = "constraint", visemes: VisemeSet | None = None,
            options: SolverOptions | None = None) -> Clip:
    """Animate ``tags`` with ``method`` (one of `METHODS`)."""
    options = options or SolverOptions()
    if method == "constraint":
        return solve_constraint(tags, visemes, options)
    if method == "baseline":
        return solve_baseline(tags, visemes, options)
    if method == "dominance":
        return solve_dominance(tags, visemes, options)
    raise ValueError(f"unknown method {method!r} (expected one of {', '.join(METHODS)})")


__all__ = ["METHODS", "SolverOptions", "animate", "solve_baseline", "solve_constraint",
           "solve_dominance"]
