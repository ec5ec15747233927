"""benchmarks/expert_success.py: one seeded episode of the scripted expert per task."""

import re

import pytest

from benchmarks import expert_success
from sitcom_gym import WIDOWX_TASKS


def test_one_episode_per_task_prints_each_task_and_their_average(capsys):
    expert_success.main(["--episodes", "1", "--image-size", "32"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "scripted expert, domain=sim, noise=0.0, seeds 90000..90000"
    rows = {m.group(1): (float(m.group(2)), float(m.group(3))) for line in lines[2:-1]
            if (m := re.fullmatch(r"(\w+) +([\d.]+)% +([\d.]+)% +\d+s", line))}
    assert list(rows) == list(WIDOWX_TASKS)
    assert all(success in (0.0, 100.0) and partial in (0.0, 100.0) for success, partial in rows.values())
    average = re.fullmatch(r"average +([\d.]+)%", lines[-1])
    assert average and float(average.group(1)) == pytest.approx(sum(s for s, _ in rows.values()) / 4, abs=0.05)
