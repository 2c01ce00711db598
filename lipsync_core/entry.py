"""The ``lipsync`` executable: the dispatcher (`lipsync_core.command`), told which parts to offer.

A core command (``lipsync align ...``) is offered the core's commands alone: finding the other
parts through the installed entry points imports importlib.metadata and scans every installed
package, a tenth of a second of a one-line command. Any other command, or none, gets every
installed part's (the core's alone in a source tree that was never installed).
"""

from __future__ import annotations

import sys
from types import ModuleType

from lipsync_core import cli
from lipsync_core.command import discover
from lipsync_core.command import main as dispatch


def modules_for(argv: list[str]) -> list[ModuleType]:
    """The command modules ``lipsync ARGV`` needs: the core's alone for one of its commands."""
    if argv and argv[0] in cli.COMMANDS:
        return [cli]
    return discover() or [cli]


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    return dispatch(argv, modules_for(argv))
