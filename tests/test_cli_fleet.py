"""Many logs in one command: one output each, here or as tasks on a Dask cluster."""

from __future__ import annotations

import pytest

from lidarfeat.cli import main
from test_cli_extract import room_log


@pytest.fixture
def logs(tmp_path):
    folder = tmp_path / "logs"
    folder.mkdir()
    return [room_log(folder / f"run{i}.log", n_scans=6 + i) for i in range(3)]


def _outputs(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_several_logs_write_one_output_each(tmp_path, logs, capsys):
    out = tmp_path / "out"
    out.mkdir()
    assert main(["extract", *map(str, logs), "-o", str(out), "--output-ext", "jsonl"]) == 0
    assert sorted(_outputs(out)) == sorted([f"run{i}.jsonl{m}" for i in range(3)
                                            for m in ("", ".meta.json")])
    assert "3 of 3 logs, 21 scans" in capsys.readouterr().err
    # Each is the output of that log alone.
    alone = tmp_path / "alone.jsonl"
    assert main(["extract", str(logs[1]), "-o", str(alone), "-q"]) == 0
    assert (out / "run1.jsonl").read_bytes() == alone.read_bytes()


def test_several_logs_need_an_output_folder(tmp_path, logs, capsys):
    assert main(["extract", *map(str, logs)]) == 2
    assert "several logs need -o FOLDER" in capsys.readouterr().err
    assert main(["extract", *map(str, logs), "-o", str(tmp_path / "nowhere")]) == 2
    assert "nowhere: several logs need -o FOLDER, a folder that exists" in capsys.readouterr().err
    twin = tmp_path / "other"
    twin.mkdir()
    (twin / "run0.log").write_text(logs[0].read_text())
    assert main(["extract", str(logs[0]), str(twin / "run0.log"), "-o", str(tmp_path)]) == 2
    assert "two logs would write" in capsys.readouterr().err


def test_dask_local_cluster_gives_the_same_outputs(tmp_path, logs, capsys):
    pytest.importorskip("distributed")
    bad = logs[0].parent / "broken.log"
    bad.write_text("FLASER 3 1.0 2.0\n")
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    assert main(["extract", *map(str, logs), "-o", str(here), "-q"]) == 0
    status = main(["extract", *map(str, logs), str(bad), "-o", str(there), "-q",
                   "--dask", "local:2"])
    err = capsys.readouterr().err
    assert status == 1 and f"{bad}:" in err and err.count("error") == 1, err
    assert _outputs(there) == _outputs(here)  # the others' results are kept, byte for byte


def test_bad_dask_options(tmp_path, logs, capsys):
    assert main(["extract", str(logs[0]), "-o", str(tmp_path / "f.csv"), "--dask",
                 "local:0"]) == 2
    assert "--dask local:N needs" in capsys.readouterr().err
    assert main(["extract", str(logs[0]), "-o", str(tmp_path / "f.csv"), "--dask",
                 "bogus"]) == 2
    assert "--dask bogus: a scheduler's address with its port" in capsys.readouterr().err


def test_each_log_note_is_said_once(tmp_path, logs, capsys):
    out = tmp_path / "out"
    out.mkdir()
    assert main(["extract", *map(str, logs), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    for log in logs:
        assert err.count(f"lidarfeat: {log}: no maximum range stated") == 1, err


def test_evaluate_several_logs_on_a_local_cluster(tmp_path, logs, capsys):
    pytest.importorskip("distributed")
    import json

    folder = tmp_path / "reports"
    folder.mkdir()
    args = ["evaluate", *map(str, logs), "--detectors", "line-corner", "--gaps", "1",
            "--json", str(folder), "-q"]
    assert main(args + ["--dask", "local:2"]) == 0
    out = capsys.readouterr().out
    assert all(f"{log}:\n" in out for log in logs)
    reports = {p.name: json.loads(p.read_text()) for p in folder.iterdir()}
    assert sorted(reports) == ["run0.json", "run1.json", "run2.json"]
    assert reports["run2.json"]["scans"] == 8
    alone = tmp_path / "alone.json"
    assert main(["evaluate", str(logs[2]), "--detectors", "line-corner", "--gaps", "1",
                 "--json", str(alone), "-q"]) == 0
    want = json.loads(alone.read_text())
    assert reports["run2.json"]["detectors"]["line-corner"]["repeatability"] == \
        want["detectors"]["line-corner"]["repeatability"]


def test_quiet_means_quiet(tmp_path, logs, capsys):
    assert main(["extract", str(logs[0]), "-o", str(tmp_path / "f.csv"), "-q"]) == 0
    assert main(["view", str(logs[0]), "--scan", "1", "-o", str(tmp_path / "v.png"),
                 "-q"]) == 0
    assert capsys.readouterr().err == ""


def test_dask_chunks_of_a_long_log_give_the_local_output(tmp_path, capsys):
    pytest.importorskip("distributed")
    # One log on two workers: the log alone would leave one idle, so it is split.
    long = room_log(tmp_path / "long.log", n_scans=30, bad_lines=(4, 17))
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    options = ["--skip-bad", "--start", "1", "--output-ext", "jsonl"]
    assert main(["extract", str(long), "-o", str(here), *options, "-q"]) == 0
    assert main(["extract", str(long), "-o", str(there), *options, "--dask", "local:2",
                 "--chunk-scans", "7"]) == 0
    assert "1 of 1 logs (1 in 4 chunks), 27 scans" in capsys.readouterr().err  # 7+7+7+6
    assert _outputs(there) == _outputs(here)
    assert b'"skipped_records": {"count": 2' in (here / "long.jsonl.meta.json").read_bytes()


def test_a_failed_chunk_names_its_log_and_scans(tmp_path, logs, monkeypatch, capsys):
    distributed = pytest.importorskip("distributed")
    import lidarfeat.cli.extract as cli_extract

    real = cli_extract._extract_batch

    def failing(batch, config=None):
        if any(index == 9 for index, _ in batch):
            raise MemoryError("the worker ran out of memory")
        return real(batch, config)

    # Workers in this process, so that they run the patched function.
    monkeypatch.setattr(cli_extract, "_extract_batch", failing)
    long = room_log(logs[0].parent / "long.log", n_scans=20)
    out = tmp_path / "out"
    out.mkdir()
    # Two logs on three workers: both are split.
    with distributed.LocalCluster(n_workers=3, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        status = main(["extract", str(logs[0]), str(long), "-o", str(out), "-q",
                       "--chunk-scans", "4", "--dask", cluster.scheduler_address])
    err = capsys.readouterr().err
    assert status == 1
    assert err.count("error") == 1 and (f"lidarfeat: error: {long}: scans 8-11: MemoryError: "
                                        "the worker ran out of memory") in err, err
    # The other log's output is written, the failed log's is not, nor any part of it.
    assert sorted(_outputs(out)) == ["run0.csv", "run0.csv.meta.json"]


def test_an_interrupt_tells_the_nannies_not_to_restart_their_workers(monkeypatch):
    """Else a nanny would start a worker that the command's end leaves half-started."""
    from lidarfeat.cli import fleet

    reasons = []

    class Nanny:
        def close_gracefully(self, reason):
            reasons.append(reason)

    class Local:
        def __init__(self):
            self.workers = {"a": Nanny(), "b": Nanny()}

    monkeypatch.setattr(fleet, "_RUNNING", {Local()})
    fleet.stop_restarts()
    assert reasons == ["interrupted", "interrupted"]


def test_a_local_cluster_is_known_while_its_block_runs(tmp_path):
    pytest.importorskip("distributed")
    from lidarfeat.cli import fleet

    with fleet.cluster(("local", 1)) as client:
        assert client is not None and len(fleet._RUNNING) == 1
        (running,) = fleet._RUNNING
        assert len(running.workers) == 1
    assert not fleet._RUNNING


def test_a_failed_log_of_many_is_named_once(tmp_path, logs, capsys):
    bad = tmp_path / "odometry.log"
    bad.write_text("ODOM 0.0 0.0 0.0 0 0 0 1.0 nohost 1.0\n")
    out = tmp_path / "out"
    out.mkdir()
    assert main(["extract", str(logs[0]), str(bad), "-o", str(out), "-q"]) == 1
    err = capsys.readouterr().err
    assert f"lidarfeat: error: {bad}: no scans in the log" in err and f"{bad}: {bad}" not in err
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [f"{logs[0].name.split('.')[0]}.csv", f"{logs[0].name.split('.')[0]}.csv.meta.json"])
