"""benchmarks/any_env.py, the worked example, on a tiny budget."""

import json

import numpy as np

from benchmarks import any_env as example


def test_the_worked_example_runs_end_to_end(tmp_path, capsys):
    argv = ["--envs", "Reacher-v5", "--algo", "ppo", "--train-steps", "64", "--episodes", "2",
            "--num-candidates", "2", "--horizon", "2", "--out", str(tmp_path)]
    (result,) = example.main(argv)
    assert [e["seed"] for e in result["policy"]] == [100_000, 100_001]
    assert all(e["steps"] == 50 and e["decisions"] == 50 for e in result["sitcom"])  # execute 1: one per step
    assert all(np.isfinite(e["return"]) for e in result["sitcom"])
    # each decision's planning time is part of the SITCOM arm's measured time
    planning = sum(e["planning_s"] * e["decisions"] for e in result["sitcom"])
    assert 0 < planning <= result["eval_seconds"]["sitcom"]
    greedy = result["sitcom_greedy_candidate"]
    assert [e["seed"] for e in greedy] == [100_000, 100_001] and all(e["decisions"] == 50 for e in greedy)
    assert "| Reacher-v5 | PPO 64 steps |" in capsys.readouterr().out
    assert (tmp_path / "Reacher-v5.json").is_file() and (tmp_path / "Reacher-v5_ppo_64.zip").is_file()
    (again,) = example.main(argv)  # a rerun reuses the stored result
    assert again == json.loads((tmp_path / "Reacher-v5.json").read_text())
    assert again["policy"] == result["policy"]


def test_training_seeds_and_mixed_splits_are_refused(tmp_path, capsys):
    import pytest

    for seed, episodes in ((0, 2), (99_999, 2)):
        with pytest.raises(SystemExit):
            example.main(["--envs", "Reacher-v5", "--seed", str(seed), "--episodes", str(episodes),
                          "--out", str(tmp_path)])
        assert f"--seed {seed}" in capsys.readouterr().err
