"""The process that compiles the pipeline's later stages on a first run compiles exactly
what the pipeline calls, and does not outlive the process that started it."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import time

import pytest

_EXTRACT = """
from numba.core import event

compiled = []


class Recorder(event.Listener):
    def on_start(self, ev):
        function = ev.data["dispatcher"].py_func
        if function.__module__.startswith("lidarfeat"):
            compiled.append(function.__qualname__)

    def on_end(self, ev):
        pass


import lidarfeat
from lidarfeat import simulate

event.register("numba:compile", Recorder())
lidarfeat.extract(simulate.square_room_scan())
lidarfeat.extract(simulate.square_room_scan(), lidarfeat.Config(scales=(0.2,)))
print(" ".join(sorted(set(compiled))))
"""


def _env(tmp_path, helper: str) -> dict:
    return {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"),
            "LIDARFEAT_COMPILE_HELPER": helper}


def test_the_pipeline_loads_every_stage_the_helper_compiled(tmp_path):
    # The helper alone fills an empty cache; a pipeline run then compiles
    # its entry point only. A stage listed with other types than the
    # pipeline passes would compile again here.
    subprocess.run([sys.executable, "-m", "lidarfeat._compile_helper"], check=True,
                   env=_env(tmp_path, "0"), timeout=600, capture_output=True)
    done = subprocess.run([sys.executable, "-c", _EXTRACT], env=_env(tmp_path, "0"), check=False,
                          timeout=600, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["_detect"]


_ORPHAN = """
import os, sys, time
from lidarfeat import _compile_notice

# Started from another working directory, which holds a `lidarfeat` of its own.
os.chdir(sys.argv[1])
helper = _compile_notice._start_helper()
print(helper.pid, flush=True)
time.sleep(2)  # the helper is compiling by now
print(time.monotonic(), flush=True)
os._exit(0)
"""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            # A zombie has ended: whether it is reaped is up to the container's init.
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False
    except OSError:  # no /proc here
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True


def test_the_helper_ends_with_the_process_that_started_it(tmp_path):
    elsewhere = tmp_path / "elsewhere"
    (elsewhere / "lidarfeat").mkdir(parents=True)
    marker = tmp_path / "imported"
    (elsewhere / "lidarfeat" / "__init__.py").write_text(f"open({str(marker)!r}, 'w')\n")
    done = subprocess.run([sys.executable, "-c", _ORPHAN, str(elsewhere)],
                          env=_env(tmp_path, "1"), timeout=60, capture_output=True, text=True,
                          check=False)
    assert done.returncode == 0, done.stderr
    pid, parent_end = int(done.stdout.split()[0]), float(done.stdout.split()[1])
    while _alive(pid) and time.monotonic() < parent_end + 30:
        time.sleep(0.05)
    lived = time.monotonic() - parent_end
    if _alive(pid):
        os.kill(pid, 9)
    # The whole compile takes well over 5 s: the helper stopped, not finished.
    assert lived < 3.0, f"the compile helper outlived its parent by {lived:.1f} s"
    assert not marker.exists(), "the helper imported the lidarfeat of its working directory"


def test_no_helper_for_a_host_that_is_not_python(monkeypatch):
    from lidarfeat import _compile_notice

    monkeypatch.setenv("LIDARFEAT_COMPILE_HELPER", "1")
    monkeypatch.setattr(sys, "executable", "/usr/local/bin/uwsgi")
    assert _compile_notice._start_helper() is None


def test_no_helper_when_turned_off(monkeypatch):
    from lidarfeat import _compile_notice

    monkeypatch.setenv("LIDARFEAT_COMPILE_HELPER", "0")
    assert _compile_notice._start_helper() is None


def test_an_interrupt_kills_the_helper_at_once(monkeypatch):
    """The interrupt handler kills a helper rather than wait for it to see its input end."""
    from lidarfeat import _compile_notice
    from lidarfeat.cli import interrupts

    # A helper stuck where its watcher cannot run: it ignores its input's end.
    stuck = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"],
                             stdin=subprocess.PIPE)
    stuck.stdin.close()
    monkeypatch.setattr(_compile_notice, "_STARTED", [stuck])
    # This test's process holds no workers of the command's to sweep.
    monkeypatch.delitem(sys.modules, "multiprocessing", raising=False)

    class Exited(Exception):
        pass

    def no_exit(status):
        raise Exited(status)

    monkeypatch.setattr(interrupts.os, "_exit", no_exit)
    try:
        with pytest.raises(Exited):
            interrupts._handler(2, None)
        assert stuck.wait(timeout=5) != 0
    finally:
        logging.disable(logging.NOTSET)  # the handler silences logging for good
        if stuck.poll() is None:
            stuck.kill()
