"""lipsync_core.speech.forked: a call in a forked child gives its result or raises its exception here,
and a child that dies leaves the call to the parent (in a fresh, single-threaded process: a test
runner's own threads rightly stop the fork)."""

import subprocess
import sys

import pytest

_SCRIPT = """
import os
from lipsync_core.speech.forked import call_forked, can_fork

parent = os.getpid()

def where(x):
    return x * 2, os.getpid() != parent

def fails():
    raise ValueError("bad line 3")

def dies_in_the_child():
    if os.getpid() != parent:
        os._exit(3)
    return "in the parent"

value, in_child = call_forked(where, 21)
try:
    call_forked(fails)
    raised = False
except ValueError as e:
    raised = str(e) == "bad line 3"
print(can_fork(), value, in_child, raised, call_forked(dies_in_the_child) == "in the parent")
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forks only on Linux")
def test_a_forked_call_returns_raises_and_survives_its_child():
    r = subprocess.run([sys.executable, "-c", _SCRIPT], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["True", "42", "True", "True", "True"]


def test_no_fork_with_another_thread_running():
    import threading

    from lipsync_core.speech.forked import can_fork

    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        assert not can_fork()
    finally:
        stop.set()
        other.join()
