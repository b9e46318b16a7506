"""A child that asked to end with its parent is gone as soon as the parent is."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest
from test_compile_helper import _alive

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="the kernel's parent-death signal is Linux's")

_GRANDCHILD = "from lidarfeat._lifetime import end_with_parent; end_with_parent(); " \
              "import time; time.sleep(60)"
# The child starts a grandchild that asks to end with it, prints the grandchild's id and
# waits to be killed.
_CHILD = f"""
import subprocess, sys, time
g = subprocess.Popen([sys.executable, "-c", {_GRANDCHILD!r}])
time.sleep(1.0)
print(g.pid, flush=True)
time.sleep(60)
"""


def test_the_grandchild_ends_with_its_parent():
    child = subprocess.Popen([sys.executable, "-c", _CHILD], stdout=subprocess.PIPE, text=True)
    grandchild = int(child.stdout.readline())
    try:
        assert _alive(grandchild)
        child.kill()
        child.wait(timeout=10)
        deadline = time.monotonic() + 5
        while _alive(grandchild) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert not _alive(grandchild), "the grandchild outlived its parent"
    finally:
        if _alive(grandchild):
            os.kill(grandchild, 9)


def test_a_child_whose_parent_is_gone_already_ends_at_once():
    code = ("from lidarfeat._lifetime import end_with_parent; end_with_parent(parent=1); "
            "print('still here')")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, check=False)
    assert done.returncode == 1 and "still here" not in done.stdout
