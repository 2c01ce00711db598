"""Scratch folders for the benchmarks, removed when the benchmark exits (a run of the avatar
benchmark alone used to leave 43 MB in the temp folder)."""

from __future__ import annotations

import atexit
import shutil
import tempfile
from pathlib import Path


def scratch_dir(prefix: str) -> Path:
    """A new empty folder under the temp folder, removed at the interpreter's exit."""
    path = Path(tempfile.mkdtemp(prefix=prefix))
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    return path
