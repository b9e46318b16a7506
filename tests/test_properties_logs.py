"""Properties of the CARMEN reader on logs damaged at random, built from real lines.

The logs, the damage and the oracle are those of ``benchmarks/fuzz_logs.py``
(its docstring lists what counts as a failure); here hypothesis draws them,
deterministically, a few hundred examples per property.
"""

import random
import sys
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from lidarfeat.datasets import FormatError
from lidarfeat.datasets.carmen import CarmenLog

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import fuzz_logs  # noqa: E402

DETERMINISTIC = settings(max_examples=300, derandomize=True, database=None, deadline=None)

REAL_LINES = [(template, i) for template in fuzz_logs.TEMPLATES
              for i in range(len(template.lines))]


@DETERMINISTIC
@given(template=st.sampled_from(fuzz_logs.TEMPLATES),
       kinds=st.lists(st.sampled_from(fuzz_logs.MUTATIONS), min_size=1, max_size=3),
       seed=st.integers(0, 2 ** 32 - 1), gzipped=st.booleans())
def test_damaged_log_reads_right_or_fails_naming_its_line(tmp_path_factory, template, kinds,
                                                          seed, gzipped):
    data, damage = fuzz_logs.damaged_log(template, random.Random(seed), kinds)
    path = tmp_path_factory.mktemp("log") / ("damaged.log.gz" if gzipped else "damaged.log")
    fuzz_logs.write_log(str(path), data)
    assert fuzz_logs.check_log(str(path), template, damage) == {}


@DETERMINISTIC
@given(where=st.sampled_from(REAL_LINES), kind=st.sampled_from(fuzz_logs.MUTATIONS),
       seed=st.integers(0, 2 ** 32 - 1))
def test_one_damaged_line_is_a_counted_bad_record_or_a_consistent_scan(tmp_path_factory, where,
                                                                       kind, seed):
    template, i = where
    _, line = fuzz_logs.mutate(template.lines[i], random.Random(seed), kind)
    lines = [text.encode() for text in template.lines]
    lines[i] = line
    path = tmp_path_factory.mktemp("log") / "damaged.log"
    path.write_bytes(b"\n".join(lines) + b"\n")
    try:
        strict = list(CarmenLog(path))
    except FormatError as err:
        assert str(err).startswith(f"{path}:") and err.line is not None
        assert err.line >= i + 1  # nothing before the damage is blamed
        strict = None
    log = CarmenLog(path, skip_bad=True)
    scans = list(log)
    assert all(fuzz_logs.inconsistency(scan) is None for scan in scans)
    assert (log.n_bad == 0) == (strict is not None)
    assert len(scans) <= len(log) <= len(scans) + log.n_bad
    assert len(scans) + log.n_bad >= len(template.scan_lines)
