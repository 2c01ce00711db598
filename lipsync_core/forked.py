"""A function called in a forked child process, its result sent back: for work that must start
from this process's state as it is now and leave it untouched (espeak-ng's synthesis), or that
runs beside the caller (`lipsync_core.speech.phoneloop.start_phone_loop`)."""

from __future__ import annotations

import os
import pickle
import sys
import threading
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def can_fork() -> bool:
    """Linux only (macOS's system libraries are not safe to use in a child forked without exec)
    and this process single-threaded (a fork copies no other thread, whatever locks it held)."""
    return sys.platform.startswith("linux") and threading.active_count() == 1


def call_forked(fn: Callable[..., T], *args) -> T:
    """``fn(*args)`` computed in a forked child; its exception, if it raised one, raised here. A
    child that dies (out of memory, killed) or that cannot be forked leaves the call to this
    process. Only where `can_fork`."""
    read, write = os.pipe()
    try:
        pid = os.fork()
    except OSError:  # out of processes or memory
        os.close(read)
        os.close(write)
        return fn(*args)
    if pid == 0:  # the child: compute, send, leave without the parent's exit handlers
        code = 1
        try:
            os.close(read)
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
    with os.fdopen(read, "rb") as f:
        data = f.read()
    _, status = os.waitpid(pid, 0)
    if status != 0 or not data:
        return fn(*args)
    ok, value = pickle.loads(data)
    if not ok:
        raise value
    return value
