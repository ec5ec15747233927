"""benchmarks/policy_speed.py on a tiny compact VLA."""

import re

import pytest

from benchmarks import policy_speed
from tiny_vla import tiny_vla


def test_a_tiny_run_prints_a_row_per_batch_and_the_ratio(tmp_path, capsys):
    path = tiny_vla().save(tmp_path / "vla.pt")
    policy_speed.main(["--policy", str(path), "--threads", "1", "--calls", "2", "--batches", "1", "25",
                       "--repeats", "5"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"policy {path}: ") and lines[0].endswith("M parameters, 1 threads")
    assert lines[1] == "median (min) of 5 chunks of 2 calls"
    rows = {int(m.group(1)): float(m.group(2)) for line in lines
            if (m := re.match(r"batch +(\d+): +([\d.]+) \([\d.]+\) ms/call", line))}
    assert sorted(rows) == [1, 25] and all(ms > 0 for ms in rows.values())
    ratio = re.fullmatch(r"batch 25 / batch 1 time \(medians\): ([\d.]+)x \(target < 5x: (met|NOT met)\)", lines[-1])
    assert ratio and float(ratio.group(1)) == pytest.approx(rows[25] / rows[1], rel=0.05, abs=0.02)
