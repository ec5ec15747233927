"""benchmarks/env_speed.py on one task, one image size and a few steps."""

import pytest

from benchmarks import env_speed


def test_measure_gives_the_median_and_the_best_of_each_figure():
    result = env_speed.measure("put_carrot_on_plate", 32, steps=10, repeats=5)
    assert set(result) == {"renders_per_s", "steps_per_s", "snapshot_us", "snapshot_frac"}
    for rate in ("renders_per_s", "steps_per_s"):  # the best rate comes from the shortest time
        median, best = result[rate]
        assert 0 < median <= best
    median_us, best_us = result["snapshot_us"]
    assert 0 < best_us <= median_us
    assert result["snapshot_frac"][0] == pytest.approx(median_us * 1e-6 * result["steps_per_s"][0])


def test_a_tiny_run_prints_a_row_per_task_and_size(capsys):
    env_speed.main(["--steps", "10", "--sizes", "32", "--tasks", "put_carrot_on_plate", "--repeats", "5"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "median (best) of 5 timed chunks"
    rows = [line.split() for line in lines if line.startswith("put_carrot_on_plate")]
    assert len(rows) == 1 and rows[0][1] == "32"
    assert any(line.startswith("worst median at 32px: ") and "control steps/s" in line for line in lines)
    assert not any("targets on the medians" in line for line in lines)  # judged at 128 px only


def test_too_few_repeats_are_refused():
    with pytest.raises(SystemExit, match="--repeats must be >= 5"):
        env_speed.main(["--repeats", "3"])
