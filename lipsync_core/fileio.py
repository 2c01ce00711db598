"""Atomic file writes and JSON helpers shared by every format module."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from lipsync_core.errors import InputError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _umask()  # read once: os.umask can only be read by setting it


def usual_mode(path: str | os.PathLike) -> None:
    """Give ``path`` the permissions a plain new file gets (0666 less the umask): a temp file
    renamed into place keeps mkstemp's 0600 otherwise."""
    os.chmod(path, 0o666 & ~_UMASK)


def write_atomic(path: str | os.PathLike, data: str | bytes) -> None:
    """Write ``data`` to ``path`` via a temp file in the same folder and a rename.

    A reader never sees a half-written file, and an existing file is replaced only once the
    new content is complete and flushed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mode = "wb" if isinstance(data, bytes) else "w"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **({} if mode == "wb" else {"encoding": "utf-8"})) as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        usual_mode(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    write_atomic(path, json.dumps(obj, indent=1, allow_nan=False) + "\n")


def read_json(path: str | os.PathLike) -> Any:
    """Read a JSON file; syntax errors become `InputError` naming the line and column."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise InputError(f"cannot read file ({e.strerror})", str(path)) from None
    except UnicodeDecodeError:
        raise InputError("not UTF-8 text", str(path)) from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(f"invalid JSON: {e.msg}", str(path), f"line {e.lineno} column {e.colno}") from None


def check_header(obj: Any, fmt: str, versions: tuple[int, ...], source: str) -> None:
    """Check the ``format`` and ``version`` fields every file of ours carries."""
    if not isinstance(obj, dict):
        raise InputError(f"expected a JSON object with \"format\": \"{fmt}\"", source)
    if obj.get("format") != fmt:
        raise InputError(f"expected \"format\": \"{fmt}\", got {obj.get('format')!r}", source, "format")
    if obj.get("version") not in versions:
        raise InputError(
            f"unsupported version {obj.get('version')!r} (this reader knows {list(versions)})",
            source,
            "version",
        )
