"""Many logs, one task each: here, one after the other, or as tasks on a Dask cluster.

A fleet of robots records thousands of logs; extracting or evaluating
them is embarrassingly parallel over logs. :func:`run_tasks` runs a task
function over a list of jobs, in this process, or on Dask
(``dask.distributed``, the optional extra ``lidarfeat[dask]``) through the
client of :func:`cluster`: on a
running scheduler (``--dask tcp://host:8786``, such as one started by
dask-jobqueue on a SLURM cluster) or on a :class:`~distributed.LocalCluster`
of this machine (``--dask local`` or ``local:N`` for N worker processes).
``lidarfeat extract`` also splits a long log into chunks of scans, each a
task of its own (:mod:`lidarfeat.cli.extract`).
Every task writes its own output atomically, so a failed task costs only
its own log: the others' outputs are kept, and the failures are listed,
each naming its log. Workers on other machines need lidarfeat installed
and the logs and output folder at the same paths (a shared file system).
"""

from __future__ import annotations

import logging
import signal
import sys
import threading
from pathlib import Path

from .._extras import require

__all__ = ["about", "cluster", "output_name", "parse_dask", "run_tasks"]

#: File name endings that name a log's format, not the log, in output names.
_LOG_SUFFIXES = (".log.gz", ".clf.gz", ".carmen.gz", ".csv.gz", ".log", ".clf", ".carmen",
                 ".bag", ".db3", ".mcap", ".npz", ".csv", ".mat")


def output_name(log) -> str:
    """The name a log's outputs take in an output folder: its file name without format endings.

    Examples
    --------
    >>> output_name("/data/intel-corrected.log.gz"), output_name("run_2024/"), output_name("a.bag")
    ('intel-corrected', 'run_2024', 'a')
    """
    name = Path(log).name
    for suffix in _LOG_SUFFIXES:
        if name.lower().endswith(suffix) and len(name) > len(suffix):
            return name[:-len(suffix)]
    return name


def parse_dask(text: str | None):
    """``--dask`` as ``(kind, value)``: ``("local", workers or None)`` or ``("address", text)``.

    Examples
    --------
    >>> parse_dask("local"), parse_dask("local:3"), parse_dask("tcp://10.0.0.5:8786")
    (('local', None), ('local', 3), ('address', 'tcp://10.0.0.5:8786'))
    >>> parse_dask("local:zero")
    Traceback (most recent call last):
    ...
    ValueError: --dask local:N needs a whole number of workers N >= 1, got 'zero'
    >>> parse_dask("bogus")
    Traceback (most recent call last):
    ...
    ValueError: --dask bogus: a scheduler's address with its port (tcp://host:8786, host:8786), or local[:N]
    """
    if text is None:
        return None
    if text == "local":
        return ("local", None)
    if text.startswith("local:"):
        n = text.split(":", 1)[1]
        if not n.isdigit() or int(n) < 1:
            raise ValueError(f"--dask local:N needs a whole number of workers N >= 1, got {n!r}")
        return ("local", int(n))
    scheme, sep, rest = text.partition("://")
    if sep and scheme == "inproc":  # a scheduler in this process
        return ("address", text)
    host, _, port = (rest if sep else text).rpartition(":")
    if not ((not sep or scheme) and host and not host.endswith(":") and port.isdigit()):
        raise ValueError(f"--dask {text}: a scheduler's address with its port "
                         "(tcp://host:8786, host:8786), or local[:N]")
    return ("address", text)


def about(log, message: str) -> str:
    """`message` about `log`, named once: many messages start with the file already.

    Examples
    --------
    >>> about("a.log", "a.log: no scans in the log"), about("a.log", "out of memory")
    ('a.log: no scans in the log', 'a.log: out of memory')
    """
    return message if message.startswith(f"{log}:") else f"{log}: {message}"


def run_tasks(task, jobs: list, *, client=None, bar=None) -> tuple[list, list]:
    """Run ``task(job)`` for every job; the results and the failures, in the jobs' order.

    Parameters
    ----------
    task : callable
        A module-level function (Dask sends it to its workers by reference).
        It returns a result, or raises an exception whose message names
        what failed.
    jobs : list
        One item per log, passed to `task` as it is.
    client : distributed.Client, optional
        From :func:`cluster`; None runs here, one job after the other.
    bar : tqdm bar, optional
        Advanced by one as each task ends.

    Returns
    -------
    results : list of (job, result)
    failures : list of (job, str)
        The message of each failed task's exception.
    """
    done = {}
    if client is None:
        for i, job in enumerate(jobs):
            done[i] = _outcome(task, job)
            if bar is not None:
                bar.update()
    else:
        distributed = require("distributed", "dask", "running on a Dask cluster")
        futures = {client.submit(_outcome, task, job, pure=False): i
                   for i, job in enumerate(jobs)}
        for future in distributed.as_completed(futures):
            done[futures[future]] = future.result()
            if bar is not None:
                bar.update()
    results = [(jobs[i], value) for i, (ok, value) in sorted(done.items()) if ok]
    failures = [(jobs[i], value) for i, (ok, value) in sorted(done.items()) if not ok]
    return results, failures


def _outcome(task, job):
    """(True, result) or (False, message): a task's failure travels back as text."""
    try:
        return True, task(job)
    except Exception as exc:  # noqa: BLE001: each log's failure is reported, the rest go on
        return False, str(exc) or type(exc).__name__


#: The local clusters of the ``with`` blocks running now, for :func:`stop_restarts`.
_RUNNING: set = set()


def stop_restarts() -> None:
    """Tell the nannies of every local cluster running not to restart a worker that ends.

    For an interrupt (:mod:`lidarfeat.cli.interrupts`): it kills the workers,
    and a nanny would start a new one from its own thread, which the end of
    this process would leave half-started, printing a traceback of its own.
    """
    for local in list(_RUNNING):
        for nanny in list(getattr(local, "workers", {}).values()):
            stop = getattr(nanny, "close_gracefully", None)
            if stop is not None:
                stop(reason="interrupted")


class cluster:
    """A Dask client for :func:`parse_dask`'s value, for a ``with`` block; None for None.

    On the scheduler at an address, or on a :class:`~distributed.LocalCluster`
    made for the block (and closed with it).
    """

    def __init__(self, dask):
        self.dask = dask
        self.client = self.cluster = None

    def __enter__(self):
        if self.dask is None:
            return None
        d = require("distributed", "dask", "running on a Dask cluster")
        self.kind, self.value = self.dask
        try:
            if self.kind == "local":
                # The worker processes' resource tracker cleans up after an
                # interrupt and warns that it had to: its job, not news for
                # the user. It takes this process's warning options.
                quiet_tracker = "ignore::UserWarning:multiprocessing.resource_tracker"
                if quiet_tracker not in sys.warnoptions:
                    sys.warnoptions.append(quiet_tracker)
                # One thread per worker process: the detector's kernels are
                # single-threaded, and a task is a log or a chunk of one.
                # silence_logs: the workers' own log lines (a cancelled task on Ctrl-C,
                # which reaches them through the terminal too) are not the user's news.
                # The workers start with Ctrl-C ignored (a child process keeps an
                # ignored signal): the terminal sends it to them too, and a worker
                # it killed would be restarted, and fail, while this process closes
                # the cluster. They stop when the cluster closes.
                main = threading.current_thread() is threading.main_thread()
                previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
                try:
                    self.cluster = d.LocalCluster(n_workers=self.value, threads_per_worker=1,
                                                  processes=True, dashboard_address=None,
                                                  silence_logs=logging.CRITICAL)
                finally:
                    if main:
                        signal.signal(signal.SIGINT, previous)
                _RUNNING.add(self.cluster)
                self.client = d.Client(self.cluster)
            else:
                self.client = d.Client(self.value, timeout="30s")
        except (OSError, TimeoutError) as exc:
            raise OSError(f"--dask {self.value or 'local'}: cannot reach the scheduler "
                          f"({exc})") from None
        return self.client

    def __exit__(self, *exc):
        if self.client is None:
            return
        self.client.close()
        if self.cluster is not None:
            _RUNNING.discard(self.cluster)
            self.cluster.close()
