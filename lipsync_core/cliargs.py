"""What every part's command line shares: velocity specs, the solver's options, progress,
and the error line. The parts' ``cli.py`` modules build on these; no library module calls them.

Every parser here raises :class:`InputError` naming the option, so a bad value exits with code 2
and a one-line reason (the dispatcher in ``lipsync_core.command`` prints it).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from lipsync_core import rig
from lipsync_core.errors import InputError
from lipsync_core.methods import SolverOptions
from lipsync_core.methods.options import VELOCITY_MODES


def parse_velocity(text: str) -> float | dict[str, float]:
    """``5``, ``inf``, ``jaw_down=3,mouth_open=6`` or ``5,jaw_down=3`` (a default, then
    per-parameter overrides), in fractions of full travel per second."""
    default = math.inf
    per: dict[str, float] = {}
    for part in text.split(","):
        part = part.strip()
        name, _, value = part.rpartition("=")
        try:
            v = float(value)
        except ValueError:
            raise InputError(f"{value!r} is not a number (expected e.g. 5, inf or jaw_down=3)",
                             "--max-velocity") from None
        if not v > 0:
            raise InputError(f"velocity must be > 0 (or inf), got {value}", "--max-velocity")
        if not name:
            default = v
        elif name not in rig.PARAMETERS:
            raise InputError(f"unknown parameter {name!r} (expected one of "
                             f"{', '.join(rig.PARAMETERS)})", "--max-velocity")
        else:
            per[name] = v
    if not per:
        return default
    return {p: per.get(p, default) for p in rig.PARAMETERS}


def add_solver_options(p: argparse.ArgumentParser) -> None:
    """The solver's options, the same on every command that animates."""
    p.add_argument("--max-velocity", default="inf", metavar="V",
                   help="max articulator speed in travel/s: a number, inf, or name=V pairs "
                        "(e.g. 5,jaw_down=3); default inf (no velocity pass)")
    p.add_argument("--velocity-mode", choices=VELOCITY_MODES, default="contact",
                   help="contact (default): seals, lip-teeth contacts and vowel openings are kept, "
                        "the limit holds everywhere else (spans where it cannot are reported); "
                        "paper: the exact pass of the paper's Fig. 5; strict: |curve'| <= V "
                        "everywhere on the final curve, contacts or not")
    p.add_argument("--pause-threshold", type=float, default=SolverOptions.pause_threshold,
                   metavar="S", help="gap (s) that returns a track to neutral (default %(default)s)")
    p.add_argument("--ramp", type=float, default=SolverOptions.ramp, metavar="S",
                   help="time (s) a motion starts before its first constraint (default %(default)s)")
    p.add_argument("--instants", action="store_true",
                   help="the paper's reading: each constraint at its tag's onset instant, not over its "
                        "viseme's span of the sound (with --velocity-mode paper: the paper's method)")


def solver_options(args: argparse.Namespace) -> SolverOptions:
    """:class:`SolverOptions` from the options :func:`add_solver_options` added."""
    try:
        return SolverOptions(pause_threshold=args.pause_threshold, ramp=args.ramp,
                             max_velocity=parse_velocity(args.max_velocity),
                             velocity_mode=args.velocity_mode,
                             spans=not getattr(args, "instants", False))
    except ValueError as e:
        if isinstance(e, InputError):
            raise
        raise InputError(str(e), "options") from None


def error_line(command: str, message: str) -> str:
    """The one line a failed command prints on stderr: ``lipsync COMMAND: error: MESSAGE``."""
    return f"lipsync {command}: error: {message}"


def fail(command: str, message: str, code: int = 1) -> int:
    """Print the error line and return ``code`` (1: the work failed; 2 is for bad input)."""
    print(error_line(command, message), file=sys.stderr)
    return code


@contextmanager
def progress(title: str, quiet: bool | None = None) -> Iterator[Callable[..., None]]:
    """A progress bar on stderr with rate and time left; yields ``update(done, total, *_)``.

    Quiet (nothing drawn) when stderr is not a terminal, so logs and pipes stay clean."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    console = Console(stderr=True)
    if quiet is None:
        quiet = not console.is_terminal
    bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                   TaskProgressColumn(), TimeElapsedColumn(), TextColumn("eta"), TimeRemainingColumn(),
                   console=console, disable=quiet, transient=False)
    task = bar.add_task(title, total=None)

    def update(done: int, total: int, label: str | None = None, *_) -> None:
        if label is not None:
            bar.update(task, completed=done, total=total, description=f"{title}: {label}")
        else:
            bar.update(task, completed=done, total=total)

    with bar:
        yield update
