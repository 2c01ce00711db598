"""Lip-sync methods: each turns a `TagTrack` into a `Clip` with the same inputs and outputs.

- ``constraint``: the paper's constraint solver (`lipsync_core.methods.constraint`).
- ``baseline``: interpolation between full viseme poses, the traditional method.
- ``dominance``: Cohen & Massaro's dominance-function co-articulation model.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from lipsync_core.methods.options import SolverOptions

if TYPE_CHECKING:
    from lipsync_core.clip import Clip
    from lipsync_core.tags import TagTrack
    from lipsync_core.visemes import VisemeSet

#: The methods by name. A new method is a function (tags, visemes, options) -> Clip, named here
#: and in `_solvers`.
METHODS = ("constraint", "baseline", "dominance")


def _solvers() -> dict:
    # imported when a clip is solved, not when a command starts (~30 ms of a one-line command
    # that solves nothing, e.g. `lipsync align`)
    from lipsync_core.methods.baseline import solve_baseline  # off start-up: 40 ms
    from lipsync_core.methods.constraint import solve_constraint
    from lipsync_core.methods.dominance import solve_dominance

    return {"constraint": solve_constraint, "baseline": solve_baseline, "dominance": solve_dominance}


def __getattr__(name: str):
    if name == "SOLVERS":
        return _solvers()
    if name in ("solve_constraint", "solve_baseline", "solve_dominance"):
        return _solvers()[name.removeprefix("solve_")]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def animate(tags: TagTrack, method: str = "constraint", visemes: VisemeSet | None = None,
            options: SolverOptions | None = None) -> Clip:
    """Animate ``tags`` with ``method`` (one of `METHODS`)."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r} (expected one of {', '.join(METHODS)})")
    return _solvers()[method](tags, visemes, options or SolverOptions())


__all__ = ["METHODS", "SOLVERS", "SolverOptions", "animate", "solve_baseline", "solve_constraint",
           "solve_dominance"]
