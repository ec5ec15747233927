"""benchmarks/imagination_gap.py on a tiny untrained world model (it copies its input frame)."""

import json

import numpy as np
import pytest
import torch

from benchmark_loader import load_benchmark


@pytest.fixture(scope="module")
def copy_model_path(tmp_path_factory):
    from sitcom_gym.checkpoint_io import save_checkpoint
    from sitcom_gym.world_model.dynamics import ConvDynamicsModel, DynamicsConfig

    torch.manual_seed(0)
    model = ConvDynamicsModel(DynamicsConfig(arch="conv_film", patch_size=8, channels=8, encoder_blocks=1,
                                             middle_blocks=1, decoder_blocks=1, cond_dim=8))
    path = tmp_path_factory.mktemp("wm") / "model.pt"
    save_checkpoint(path, model.checkpoint_state())
    return path


def test_gap_on_a_copying_model(copy_model_path, tmp_path):
    gap = load_benchmark("imagination_gap")
    with torch.inference_mode(False):
        report = gap.main(["--world-model", str(copy_model_path), "--tasks", "PutCarrotOnPlate",
                           "--states-per-task", "2", "--num-candidates", "2", "--horizon", "3",
                           "--closed-loop-seeds", "1", "--out", str(tmp_path)])
    task = report["tasks"]["PutCarrotOnPlate"]
    assert task["decisions"] == 2
    # Step 1 runs the same first action in both plans from the same state: no regret, same pick.
    assert task["candidate_regret"][0] == 0.0 and task["decision_regret"][0] == 0.0
    assert np.all(np.asarray(task["_raw"]["same_pick"])[:, 0] == 1.0)
    # The untrained model keeps the start frame and state, so its end-effector lags the real one.
    assert task["ee_cm"][0] > 0.0 and all(np.isfinite(task["ee_cm"]))
    # ... and so its frames differ from the rendered ones, by a mean pixel error within 0-255.
    assert len(task["frame_mae"]) == 3 and all(0.0 < e < 255.0 for e in task["frame_mae"])
    assert len(task["action_mm"]) == 3 and task["closed_loop"]["episodes"] == 1
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["tasks"]["PutCarrotOnPlate"]["decisions"] == 2
    assert "| 3 |" in (tmp_path / "results.md").read_text()


def test_noisy_simulator_controls(copy_model_path, tmp_path):
    gap = load_benchmark("imagination_gap")
    with torch.inference_mode(False):
        report = gap.main(["--world-model", str(copy_model_path), "--tasks", "PutCarrotOnPlate",
                           "--states-per-task", "2", "--num-candidates", "3", "--horizon", "3",
                           "--closed-loop-seeds", "0", "--noisy-sim", "0", "60", "--out", str(tmp_path)])
    assert (tmp_path / "noise_ceiling.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    task, pooled = report["tasks"]["PutCarrotOnPlate"], report["all"]
    # Sigma 0 repeats the EnvSim plan exactly: no regret, the same pick at every step.
    assert task["noisy0_decision_regret"] == [0.0, 0.0, 0.0]
    assert np.all(np.asarray(task["_raw"]["noisy0_same_pick"]) == 1.0)
    assert pooled["noisy0_regret_over_spread"] == [0.0, 0.0, 0.0]
    # The first action is shared, so even heavy noise changes nothing at step 1.
    assert task["noisy60_decision_regret"][0] == 0.0
    assert len(pooled["noisy60_same_pick_clear"]) == 3
    assert all(np.isfinite(pooled["noisy60_regret_over_spread"]))
    assert set(pooled["ci95"]) == {"regret_over_spread", "same_pick_clear", "noisy0_regret_over_spread",
                                   "noisy0_same_pick_clear", "noisy60_regret_over_spread", "noisy60_same_pick_clear"}
    assert pooled["ci95"]["noisy0_regret_over_spread"] == [[0.0, 0.0]] * 3


def test_bootstrap_intervals_bracket_the_pooled_figures():
    gap = load_benchmark("imagination_gap")
    rng = np.random.default_rng(1)
    spread = rng.uniform(0.0, 1.0, (40, 2))
    spread[:, 0] = 0.0  # no clear decision at step 1
    raw = {"spread": spread, "decision_regret": rng.uniform(0.0, 0.5, (40, 2)),
           "same_pick": rng.integers(0, 2, (40, 2)).astype(float)}
    ci = gap.bootstrap_intervals(raw, clear_spread=0.05)
    ratio = raw["decision_regret"][:, 1].mean() / spread[:, 1].mean()
    low, high = ci["regret_over_spread"][1]
    assert low < ratio < high
    clear = spread[:, 1] > 0.05
    low, high = ci["same_pick_clear"][1]
    assert low < raw["same_pick"][clear, 1].mean() < high
    assert np.isnan(ci["same_pick_clear"][0]).all()
    # Identical decisions leave nothing to resample: the interval collapses onto the figure.
    flat = {k: np.ones((10, 2)) for k in ("spread", "decision_regret", "same_pick")}
    assert gap.bootstrap_intervals(flat, 0.05)["regret_over_spread"] == [[1.0, 1.0], [1.0, 1.0]]


def test_noisy_frames_keep_the_image_type():
    gap = load_benchmark("imagination_gap")
    image = np.full((4, 4, 3), 250, np.uint8)
    noisy = gap.noisy_frames(20.0, np.random.default_rng(0))({"image": image, "state": np.zeros(7)})["image"]
    assert noisy.dtype == np.uint8 and noisy.shape == image.shape
    assert noisy.max() == 255 and not np.array_equal(noisy, image)


def test_gap_refuses_seeds_outside_validation():
    gap = load_benchmark("imagination_gap")
    with pytest.raises(ValueError, match="validation range"):
        gap.main(["--first-seed", "100000"])
    with pytest.raises(ValueError, match="validation range"):
        gap.main(["--first-seed", "89000"])
    with pytest.raises(ValueError, match="--noisy-sim -1"):
        gap.main(["--noisy-sim", "-1"])
