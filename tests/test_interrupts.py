"""Ctrl-C and SIGTERM at any moment: exit 130, one line, no traceback, no output left behind.

Each test starts the real command line in a process of its own, waits
until it is in the phase under test (importing numba, compiling the
kernels, extracting, evaluating), sends a real signal and checks what the
user sees. Ctrl-C is sent as a terminal sends it, to the whole process
group (workers included); SIGTERM as a supervisor sends it, to the main
process alone.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from test_cli_extract import room_log

MESSAGE = "lidarfeat: interrupted; no output written"
TIMEOUT = 120.0


class Command:
    """The command line in a new process group, its standard error read as it comes."""

    def __init__(self, args, cwd, env=None):
        self.lines: list[str] = []
        self.proc = subprocess.Popen(
            [sys.executable, *args], cwd=cwd, env={**os.environ, **(env or {})},
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            start_new_session=True)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stderr:
            self.lines.append(line)

    def wait_for(self, ready, what: str) -> None:
        deadline = time.monotonic() + TIMEOUT
        while not ready():
            if self.proc.poll() is not None:
                pytest.fail(f"finished (status {self.proc.returncode}) before {what}: "
                            f"{''.join(self.lines)}")
            if time.monotonic() > deadline:
                self.proc.kill()
                pytest.fail(f"no {what} within {TIMEOUT:.0f} s")
            time.sleep(0.01)

    def interrupt(self, sig) -> tuple[int, str]:
        """Send `sig` (SIGINT to the group, SIGTERM to the process); status and stderr."""
        if sig == signal.SIGINT:
            os.killpg(self.proc.pid, sig)
        else:
            self.proc.send_signal(sig)
        status = self.proc.wait(timeout=TIMEOUT)
        self._reader.join(timeout=10)
        _no_process_left(self.proc.pid)
        return status, "".join(self.lines)


def _no_process_left(group: int) -> None:
    """Every process of the group (workers too) is gone within a few seconds."""
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            os.killpg(group, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)
    os.killpg(group, signal.SIGKILL)
    pytest.fail("worker processes outlived the interrupted command")


def _check(status: int, err: str, folder, expect_files) -> None:
    assert status == 130, err
    assert "Traceback" not in err and "Error" not in err, err
    assert err.rstrip("\n").splitlines()[-1] == MESSAGE, err
    assert sorted(os.listdir(folder)) == sorted(expect_files)


@pytest.fixture(scope="module")
def long_log(tmp_path_factory):
    return room_log(tmp_path_factory.mktemp("logs") / "long.log", n_scans=3000)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_while_importing(tmp_path, long_log, sig):
    out = tmp_path / "f.csv"
    # -X importtime reports each module as its import completes: the first
    # numba submodule means numba, the slowest import, is under way.
    cmd = Command(["-X", "importtime", "-m", "lidarfeat", "extract", str(long_log), "-o",
                   str(out)], cwd=tmp_path)
    cmd.wait_for(lambda: any("numba." in line for line in cmd.lines), "numba import")
    status, err = cmd.interrupt(sig)
    _check(status, err, tmp_path, [])


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_while_compiling(tmp_path, long_log, sig):
    out = tmp_path / "f.csv"
    # An empty cache folder: the kernels are compiled, not loaded.
    cmd = Command(["-m", "lidarfeat", "extract", str(long_log), "-o", str(out)], cwd=tmp_path,
                  env={"NUMBA_CACHE_DIR": str(tmp_path / "cache")})
    cmd.wait_for(lambda: any("compiling the detector kernels" in line for line in cmd.lines),
                 "compile notice")
    time.sleep(0.5)
    status, err = cmd.interrupt(sig)
    _check(status, err, tmp_path, ["cache"])


# Several moments, so that some signals land inside a compiled kernel's call.
@pytest.mark.parametrize("sig,delay,workers", [
    (signal.SIGINT, 0.0, 1), (signal.SIGINT, 0.13, 1), (signal.SIGINT, 0.31, 1),
    (signal.SIGTERM, 0.0, 1), (signal.SIGTERM, 0.17, 1), (signal.SIGTERM, 0.29, 1),
    (signal.SIGINT, 0.2, 2), (signal.SIGTERM, 0.2, 2),
])
def test_while_extracting(tmp_path, long_log, sig, delay, workers):
    out = tmp_path / "f.csv"
    out.write_text("old\n")
    cmd = Command(["-m", "lidarfeat", "extract", str(long_log), "-o", str(out),
                   "--workers", str(workers)], cwd=tmp_path)
    cmd.wait_for(lambda: any(p.suffix == ".part" for p in tmp_path.iterdir()), "output")
    time.sleep(delay)
    status, err = cmd.interrupt(sig)
    _check(status, err, tmp_path, ["f.csv"])
    assert out.read_text() == "old\n"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_while_evaluating(tmp_path, long_log, sig):
    cmd = Command(["-m", "lidarfeat", "evaluate", str(long_log), "--detectors",
                   "structure-tensor,line-corner", "--json", str(tmp_path / "r.json"),
                   "--plot", str(tmp_path / "r.png")], cwd=tmp_path)
    cmd.wait_for(lambda: any("running" in line for line in cmd.lines), "evaluation")
    time.sleep(0.3)
    status, err = cmd.interrupt(sig)
    _check(status, err, tmp_path, [])


# Three logs on two workers: a task each; one log: its chunks are tasks too.
@pytest.mark.parametrize("n_logs", [3, 1])
def test_while_a_local_dask_cluster_extracts(tmp_path, n_logs):
    pytest.importorskip("distributed")
    logs = [room_log(tmp_path / f"run{i}.log", n_scans=1500) for i in range(n_logs)]
    out = tmp_path / "out"
    out.mkdir()
    cmd = Command(["-m", "lidarfeat", "extract", *map(str, logs), "-o", str(out), "--dask",
                   "local:2"], cwd=tmp_path)
    cmd.wait_for(lambda: any(p.suffix == ".part" for p in out.iterdir()), "output")
    time.sleep(0.3)
    status, err = cmd.interrupt(signal.SIGINT)
    _check(status, err, out, [])
