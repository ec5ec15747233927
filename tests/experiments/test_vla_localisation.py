"""experiments/vla_localisation.py: a tiny VLA's object head read along one greedy episode per task."""

import re

import pytest

from experiments import vla_localisation
from sitcom_gym.catalog import EPISODE_STEPS, TASK_MODULES
from tiny_vla import tiny_vla


def test_one_episode_per_task_prints_the_errors_by_distance_and_task(tmp_path, capsys):
    path = tiny_vla(image_size=16).save(tmp_path / "vla.pt")
    vla_localisation.main(["--policy", str(path), "--episodes", "1"])
    lines = capsys.readouterr().out.splitlines()
    frames = sum(EPISODE_STEPS.values())  # every step of every episode, whether or not it ended early
    assert lines[0] == f"policy {path}: {frames} frames, 1 episodes per task from seed 90000"
    by_distance = [re.fullmatch(r" *(> 10 cm|5-10 cm|< 5 cm) +(\d+) +([\d.]+) \(med\) +([\d.]+) \(med\)", line)
                   for line in lines[2:lines.index("")]]
    assert by_distance and all(by_distance)
    assert sum(int(m.group(2)) for m in by_distance) == frames
    tasks = [line.split()[0] for line in lines[lines.index("") + 2:]]
    assert tasks == list(TASK_MODULES)


def test_a_policy_without_an_object_head_is_refused(tmp_path):
    path = tiny_vla(image_size=16, object_head=False).save(tmp_path / "vla.pt")
    with pytest.raises(SystemExit, match="has no object head"):
        vla_localisation.main(["--policy", str(path), "--episodes", "1"])
