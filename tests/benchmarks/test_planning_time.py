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


def test_each_n_gets_its_floor_and_the_decisions_ratio_to_it(tiny_world_model, capsys):
    import re

    table = bench.main(["--candidates", "1,2", "--horizon", "2", "--repeats", "5", "--policy", "noise",
                        "--world-model", str(tiny_world_model(64)), "--threads", "1", "--replay-steps", "",
                        "--skip", "envsim,wm_oracle"])
    printed = capsys.readouterr().out
    number = r"([\d.e+-]+)"
    floors = [float(x) for x in re.search(rf"\| FLOP floor \| {number} \| {number} \|", printed).groups()]
    ratios = [float(x) for x in re.search(
        r"\| World Model \+ learned reward / floor \(medians\) \| ([\d.]+) \| ([\d.]+) \|", printed).groups()]
    assert 0 < floors[0] < floors[1]  # twice the candidates, twice the arithmetic
    assert abs(floors[1] / floors[0] - 2) < 0.01
    for n, floor, ratio in zip((1, 2), floors, ratios):  # floors to 3 digits, ratios to 2 decimals
        assert abs(ratio - table["wm_learned"][n][0] / floor) <= 0.004 * ratio + 0.006
    assert re.search(r"matmul throughput \d+ before and \d+ after the timings, GFLOP/s", printed)
    rows = {int(line.split("|")[1]): [float(x) for x in line.split("|")[2:7]]
            for line in printed.splitlines() if re.match(r"\| \d+ \| [\d.]+ \| ", line)}
    assert sorted(rows) == [1, 2]
    for n, (policy, policy_floor, steps, steps_floor, score) in rows.items():
        assert policy_floor == 0  # the zero-action policy has no arithmetic
        assert steps_floor > 0 and min(policy, steps, score) >= 0
        # parts of each decision: their medians add up to about the decisions' median, never to much more
        assert policy + steps + score <= 2 * table["wm_learned"][n][0] + 0.01


def test_bf16_counts_the_decisions_whose_chosen_candidate_moves(tiny_world_model, capsys):
    bench.main(["--candidates", "2", "--horizon", "2", "--repeats", "5", "--policy", "noise",
                "--world-model", str(tiny_world_model(64)), "--threads", "1", "--replay-steps", "",
                "--skip", "envsim,wm_oracle", "--precision", "bf16", "--agreement-decisions", "2"])
    printed = capsys.readouterr().out
    assert "world model: " in printed and ", on cpu, bf16;" in printed
    assert "Chosen candidate, bf16 against fp32" in printed
    line = next(line for line in printed.splitlines() if line.startswith("  n=2: the same in "))
    same, total = (int(x) for x in line.split("the same in ")[1].split(" decisions")[0].split(" of "))
    assert total == 2 * 3 and 0 <= same <= total  # 2 draws from each of the 3 start states


def test_an_unknown_or_absent_device_is_refused_before_any_work():
    with pytest.raises(ValueError, match=r"Device 'cuda:99' is not available on this machine; available: cpu"):
        bench.main(["--device", "cuda:99"])
    with pytest.raises(ValueError, match=r"Unknown device 'tpu'"):
        bench.main(["--device", "tpu"])
    with pytest.raises(ValueError, match=r"Unknown precision 'fp16'"):
        bench.main(["--precision", "fp16"])
