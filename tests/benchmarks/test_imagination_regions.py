"""benchmarks/imagination_regions.py: which pixels of an imagined frame the comparison swaps, and a tiny run."""

import json

import numpy as np
import pytest
import torch

from benchmark_loader import load_benchmark
from tiny_vla import tiny_vla


def _copy_model(image_size=16):
    from sitcom_gym.world_model.dynamics import ConvDynamicsModel, DynamicsConfig

    torch.manual_seed(0)
    return ConvDynamicsModel(DynamicsConfig(arch="conv_film", image_size=image_size, patch_size=8, channels=8,
                                            encoder_blocks=1, middle_blocks=1, decoder_blocks=1, cond_dim=8)).eval()


class _FixedMask:
    """A painter stand-in whose silhouette covers every pixel or none."""

    def __init__(self, everywhere: bool):
        self.everywhere = everywhere

    def paint(self, states):
        mask = np.full((len(states), 16, 16), self.everywhere)
        return np.zeros(mask.shape + (3,), np.uint8), mask


def _windows(n=2, length=3):
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (n, length + 1, 16, 16, 3), dtype=np.uint8)
    states = rng.uniform(-0.1, 0.1, (n, length + 1, 7)).astype(np.float32)
    actions = rng.uniform(-0.05, 0.05, (n, length, 7)).astype(np.float32)
    return images, states, actions, ["move the square"] * n


@pytest.mark.parametrize("everywhere", [True, False])
def test_the_arm_region_decides_which_frame_is_swapped(everywhere):
    regions = load_benchmark("imagination_regions")
    figures = regions.region_figures(_copy_model(), tiny_vla(), _FixedMask(everywhere), *_windows())
    assert all(len(v) == 3 and np.isfinite(v).all() for v in figures.values())
    assert (figures["imagined_mm"] > 0).all()  # the copying model's frames are not the rendered ones
    if everywhere:  # the arm is the whole frame: fixing it is the rendered frame, fixing the rest changes nothing
        np.testing.assert_array_equal(figures["arm_fixed_mm"], 0.0)
        np.testing.assert_allclose(figures["scene_fixed_mm"], figures["imagined_mm"])
        assert (figures["arm_share"] == 1.0).all() and (figures["error_scene"] == 0.0).all()
    else:
        np.testing.assert_allclose(figures["arm_fixed_mm"], figures["imagined_mm"])
        np.testing.assert_array_equal(figures["scene_fixed_mm"], 0.0)
        assert (figures["arm_share"] == 0.0).all() and (figures["error_arm"] == 0.0).all()


def test_a_tiny_run_writes_its_report(tmp_path):
    from sitcom_gym.checkpoint_io import save_checkpoint
    from sitcom_gym.data.episodes import Episode, write_episode

    rng = np.random.default_rng(1)
    data = tmp_path / "data"
    for i in range(4):
        steps = 6
        states = np.tile(np.array([0.3, 0.0, 0.1, 0, 0, 0, 1.0], np.float32), (steps + 1, 1))
        states[:, 0] += np.linspace(0, 0.03, steps + 1)
        write_episode(data / f"episode_{i:06d}.hdf5", Episode(
            images=rng.integers(0, 256, (steps + 1, 16, 16, 3), dtype=np.uint8), states=states,
            actions=rng.uniform(-0.05, 0.05, (steps, 7)).astype(np.float32), rewards=np.zeros(steps, np.float32),
            reward_terms={"dense": np.zeros(steps, np.float32)}, flags={"is_success": np.zeros(steps, bool)},
            instruction="move the square", meta={"seed": i, "success": False}))
    model_path = tmp_path / "wm.pt"
    save_checkpoint(model_path, _copy_model().checkpoint_state())
    policy_path = tiny_vla().save(tmp_path / "vla.pt")
    regions = load_benchmark("imagination_regions")
    report = regions.main(["--world-model", str(model_path), "--policy", str(policy_path), "--data-dirs", str(data),
                           "--holdout-every", "2", "--windows", "3", "--horizon", "4", "--out", str(tmp_path / "out")])
    assert report["windows"] == 3 and len(report["imagined_mm"]) == 4
    assert 0.0 < report["arm_share"][0] < 1.0  # the painted WidowX covers part of the 16 px frame
    assert json.loads((tmp_path / "out" / "results.json").read_text())["horizon"] == 4
    assert "| 4 |" in (tmp_path / "out" / "results.md").read_text()
    with pytest.raises(SystemExit):
        regions.main(["--windows", "0"])
