"""benchmarks/any_env.py (the worked example) and planning_time.py's copy-method comparison, tiny budgets."""

import json

import numpy as np

from benchmark_loader import BENCHMARKS, load_benchmark


def test_the_worked_example_runs_end_to_end(tmp_path, capsys):
    example = load_benchmark("any_env")
    argv = ["--envs", "Reacher-v5", "--algo", "ppo", "--train-steps", "64", "--episodes", "2",
            "--num-candidates", "2", "--horizon", "2", "--out", str(tmp_path)]
    (result,) = example.main(argv)
    assert [e["seed"] for e in result["policy"]] == [100_000, 100_001]
    assert all(e["steps"] == 50 and e["decisions"] == 50 for e in result["sitcom"])  # execute 1: one per step
    assert all(np.isfinite(e["return"]) and e["planning_s"] > 0 for e in result["sitcom"])
    assert "| Reacher-v5 | PPO 64 steps |" in capsys.readouterr().out
    assert (tmp_path / "Reacher-v5.json").is_file() and (tmp_path / "Reacher-v5_ppo_64.zip").is_file()
    (again,) = example.main(argv)  # a rerun reuses the stored result
    assert again == json.loads((tmp_path / "Reacher-v5.json").read_text())
    assert again["policy"] == result["policy"]


def test_replay_copies_plan_exactly_like_snapshots(monkeypatch):
    from sitcom_gym.policies.adapters import CallablePolicy

    monkeypatch.syspath_prepend(str(BENCHMARKS))  # planning_time imports its sibling flops.py
    timing = load_benchmark("planning_time")
    policy = CallablePolicy(lambda obs: np.array([0.02, 0, -0.01, 0, 0, 0, 1], np.float32), noise_std=0.01, seed=0)
    out = timing.snapshot_vs_replay(policy, "put_carrot_on_plate", 90_000, [0, 3], n=2, horizon=2, repeats=1)
    assert sorted(out) == [0, 3]  # snapshot_vs_replay raises if the two copy methods plan differently
    assert all(row["snapshot"] > 0 and row["replay"] > 0 for row in out.values())
