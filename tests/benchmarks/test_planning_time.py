"""benchmarks/planning_time.py: which world model a run times, the copy-method comparison, a tiny run."""

import numpy as np
import pytest
import torch

from benchmarks import planning_time as bench


def test_world_model_is_a_shipped_name_the_untrained_twin_or_a_checkpoint(tmp_path):
    from sitcom_gym.checkpoint_io import save_checkpoint
    from sitcom_gym.world_model import ConvDynamicsModel, ConvFiLMConfig

    shipped, label = bench.build_world_model("finetuned")
    assert label == "shipped 'finetuned'"
    untrained, label = bench.build_world_model("untrained")
    assert untrained.config == shipped.config and label.startswith("untrained")
    candidate = ConvDynamicsModel(ConvFiLMConfig(image_size=16, patch_size=8, channels=8,
                                                 encoder_blocks=1, middle_blocks=1, decoder_blocks=1, cond_dim=8))
    torch.nn.init.normal_(candidate.head.weight)
    save_checkpoint(tmp_path / "candidate.pt", candidate.checkpoint_state())
    loaded, label = bench.build_world_model(str(tmp_path / "candidate.pt"))
    assert label == str(tmp_path / "candidate.pt") and loaded.config == candidate.config
    torch.testing.assert_close(loaded.head.weight, candidate.head.weight)
    with pytest.raises(FileNotFoundError):
        bench.build_world_model(str(tmp_path / "missing.pt"))


def test_replay_copies_plan_exactly_like_snapshots():
    from sitcom_gym.policies.adapters import CallablePolicy

    policy = CallablePolicy(lambda obs: np.array([0.02, 0, -0.01, 0, 0, 0, 1], np.float32), noise_std=0.01, seed=0)
    out = bench.snapshot_vs_replay(policy, "put_carrot_on_plate", 90_000, [0, 3], n=2, horizon=2, repeats=1)
    assert sorted(out) == [0, 3]  # snapshot_vs_replay raises if the two copy methods plan differently
    assert all(row["snapshot"] > 0 and row["replay"] > 0 for row in out.values())


def test_a_tiny_run_prints_the_table_of_every_planner(tiny_world_model, capsys):
    table = bench.main(["--candidates", "1,2", "--horizon", "2", "--repeats", "5", "--policy", "noise",
                        "--world-model", str(tiny_world_model(64)), "--threads", "1", "--replay-steps", ""])
    assert list(table) == ["envsim", "wm_learned", "wm_oracle"]
    assert all(sorted(row) == [1, 2] and all(0 < best <= median for median, best in row.values())
               for row in table.values())
    printed = capsys.readouterr().out
    assert "| planner | n=1 | n=2 | n=max / n=min (medians) |" in printed
    for label in ("EnvSim (task reward)", "World Model + learned reward", "World Model + oracle replay",
                  "of which first-action sampling (median)"):
        assert f"| {label} | " in printed
    assert "policy 0.0 MFLOP x 2" in printed  # the zero-action policy has no arithmetic to count
    assert "snapshots (mj_getState/mj_setState)" not in printed  # --replay-steps "": no copy comparison


def test_too_few_start_states_are_refused():
    with pytest.raises(SystemExit, match="needs >= 3 start states"):
        bench.main(["--start-seeds", "90000,90001"])
