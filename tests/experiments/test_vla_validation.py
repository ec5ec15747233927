"""experiments/vla_validation.py: a tiny VLA's greedy success on one validation episode per task."""

from experiments import vla_validation
from sitcom_gym.catalog import TASK_MODULES
from tiny_vla import tiny_vla


def test_one_episode_per_task_prints_a_row_per_policy(tmp_path, capsys):
    path = str(tiny_vla(image_size=16).save(tmp_path / "vla.pt"))
    results = vla_validation.main([path, "--episodes", "1"])
    assert list(results) == [path] and list(results[path]) == [*TASK_MODULES, "mean"]
    assert all(results[path][task]["episodes"] == 1 for task in TASK_MODULES)
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == ("greedy, sim domain, 1 episodes per task from seed 91000; success % (partial success %)")
    assert lines[2] == "| policy | " + " | ".join(TASK_MODULES) + " | mean |"
    row = lines[4].split(" | ")
    assert row[0] == f"| {path}" and len(row) == 1 + len(TASK_MODULES) + 1
    mean = results[path]["mean"]
    assert row[-1] == f"{100 * mean['success']:.1f} ({100 * mean['partial_success']:.1f}) |"
