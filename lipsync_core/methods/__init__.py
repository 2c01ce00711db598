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

# A new method is a function (tags, visemes, options) -> Clip, added here.
SOLVERS = {"constraint": solve_constraint, "baseline": solve_baseline, "dominance": solve_dominance}
METHODS = tuple(SOLVERS)


def animate(tags: TagTrack, method: str = "constraint", visemes: VisemeSet | None = None,
            options: SolverOptions | None = None) -> Clip:
    """Animate ``tags`` with ``method`` (one of `METHODS`)."""
    if method not in SOLVERS:
        raise ValueError(f"unknown method {method!r} (expected one of {', '.join(METHODS)})")
    return SOLVERS[method](tags, visemes, options or SolverOptions())


__all__ = ["METHODS", "SOLVERS", "SolverOptions", "animate", "solve_baseline", "solve_constraint",
           "solve_dominance"]
