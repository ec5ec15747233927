"""benchmarks/fault_injection.py run as a script: one interrupted data collection, compared with its reference.

The pieces (file checks, comparisons, trainings crashed after a checkpoint) are tested in
tests/reliability/test_fault_injection.py.
"""

import re

import pytest

from benchmarks import fault_injection


@pytest.mark.slow
def test_one_killed_collection_recovers_identically(tmp_path, capsys):
    assert fault_injection.main(["--scenarios", "collect", "--runs", "1", "--kills", "1", "--seed", "2",
                                 "--keep", str(tmp_path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    row = [line.split() for line in lines if line.startswith("collect ")]
    assert len(row) == 1
    kills, recovered, items, lost, bad_files, tmp_left = row[0][1:7]
    assert kills in ("0", "1") and recovered == "1/1" and (lost, bad_files, tmp_left) == ("0", "0", "0")
    assert int(items) == 6  # 3 episodes of each of the two tasks, failures kept
    assert re.fullmatch(rf"total: {kills} kills injected, 1/1 runs recovered identically, 0 of 6 items lost or "
                        r"different", lines[-2])
    assert (tmp_path / "collect" / "reference" / "summary.json").is_file()
    assert (tmp_path / "collect" / "interrupted_0" / "summary.json").is_file()
