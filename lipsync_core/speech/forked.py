"""A function called in a forked child process, its result sent back: for work that must start
from this process's state as it is now and leave it untouched (espeak-ng's synthesis), or that
runs beside the caller (`lipsync_core.speech.phoneloop.start_phone_loop`)."""

from __future__ import annotations

import os
import pickle
import shutil
import sys
import tempfile
import threading
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


def can_fork() -> bool:
    """Linux only (macOS's system libraries are not safe to use in a child forked without exec)
    and this process single-threaded (a fork copies no other thread, whatever locks it held)."""
    return sys.platform.startswith("linux") and threading.active_count() == 1


class Forked(Generic[T]):
    """``fn(*args)`` begun now in a forked child (only where `can_fork`): `result` waits for it
    (the child's exception, if it raised one, raised here), `cancel` kills it. A child that dies
    (out of memory, killed) or that cannot be forked leaves the call to this process. The child's
    temporary files go in a folder of this process's, removed when the child is done: a child
    killed mid-write left them in the temp folder (12 of 50 phone decodes cancelled at once)."""

    def __init__(self, fn: Callable[..., T], *args):
        self._fn, self._args = fn, args
        self._pid: int | None = None
        self._scratch: str | None = tempfile.mkdtemp(prefix="lipsync-fork-")
        self._read, write = os.pipe()
        try:
            self._pid = os.fork()
        except OSError:  # out of processes or memory: the call runs here when asked
            os.close(self._read)
            os.close(write)
            self._cleanup()
            return
        if self._pid == 0:  # the child: compute, send, leave without the parent's exit handlers
            code = 1
            try:
                tempfile.tempdir = self._scratch
                os.close(self._read)
                try:
                    out = (True, fn(*args))
                except Exception as e:  # noqa: BLE001 - handed to the parent, which raises it
                    out = (False, e)
                with os.fdopen(write, "wb") as f:
                    pickle.dump(out, f)
                code = 0
            finally:
                os._exit(code)
        os.close(write)

    def result(self) -> T:
        if self._pid is None:
            return self._fn(*self._args)
        with os.fdopen(self._read, "rb") as f:
            data = f.read()
        _, status = os.waitpid(self._pid, 0)
        self._pid = None
        self._cleanup()
        if status != 0 or not data:
            return self._fn(*self._args)
        ok, value = pickle.loads(data)
        if not ok:
            raise value
        return value

    def cancel(self) -> None:
        if self._pid is not None:
            os.kill(self._pid, 9)
            os.close(self._read)
            os.waitpid(self._pid, 0)
            self._pid = None
            self._cleanup()

    def _cleanup(self) -> None:
        if self._scratch is not None:
            shutil.rmtree(self._scratch, ignore_errors=True)
            self._scratch = None


def call_forked(fn: Callable[..., T], *args) -> T:
    """``fn(*args)`` computed in a forked child and returned here (`Forked`)."""
    return Forked(fn, *args).result()
