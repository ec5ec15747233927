"""experiments/imagination_regions.py: which pixels of an imagined frame the comparison swaps, and a tiny run."""

import json

import numpy as np
import pytest
import torch

from experiments import imagination_regions as regions
from tiny_vla import tiny_vla


def _copy_model(image_size=16):
    from sitcom_gym.world_model import ConvDynamicsModel, ConvFiLMConfig

    torch.manual_seed(0)
    return ConvDynamicsModel(ConvFiLMConfig(image_size=image_size, patch_size=8, channels=8,
                                            encoder_blocks=1, middle_blocks=1, decoder_blocks=1, cond_dim=8)).eval()


class _LeftHalfWhenPositive:
    """A painter stand-in: the arm covers the frame's left half where ``state[0] > 0``, else nothing."""

    def paint(self, states):
        mask = np.zeros((len(states), 16, 16), bool)
        mask[np.asarray(states)[:, 0] > 0, :, :8] = True
        return np.zeros(mask.shape + (3,), np.uint8), mask


def _windows(n=2, length=3):
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (n, length + 1, 16, 16, 3), dtype=np.uint8)
    states = np.zeros((n, length + 1, 7), np.float32)
    states[0, 1:, 0] = [0.1, -0.1, 0.1]  # window 0: the arm at steps 1 and 3; window 1: never
    actions = np.zeros((n, length, 7), np.float32)
    return images, states, actions, ["move the square"] * n


def test_the_swapped_pixels_follow_the_painted_arm():
    policy = tiny_vla()
    images, states, actions, instructions = _windows()
    figures = regions.region_figures(_copy_model(), policy, _LeftHalfWhenPositive(), images, states, actions,
                                     instructions)
    # The untrained model copies its start frame (and state, which never puts the arm anywhere),
    # so each imagined step is the window's first frame; the arm is where the recorded state puts it.
    copied = images[:, :1].repeat(3, 1)
    rendered = images[:, 1:]
    mask = np.zeros((2, 3, 16, 16, 1), bool)
    mask[0, [0, 2], :, :8] = True
    np.testing.assert_allclose(figures["arm_share"], [0.25, 0.0, 0.25])  # half a frame in one of two windows
    error = np.abs(copied.astype(np.float32) - rendered).mean(-1, keepdims=True)
    np.testing.assert_allclose(figures["error_arm"], [error[0, 0, :, :8].mean(), 0.0, error[0, 2, :, :8].mean()],
                               rtol=1e-5)  # the mean over the windows that have arm pixels
    rest = [np.mean([error[w, t][~mask[w, t]].mean() for w in range(2)]) for t in range(3)]
    np.testing.assert_allclose(figures["error_scene"], rest, rtol=1e-5)
    # each frame's translation difference is the policy's on the hand-built composite
    from experiments.imagination_gap import greedy_translation

    def moved(frames, w, view_states=None):
        view_states = states[w, 1:] if view_states is None else view_states
        return 1000 * np.linalg.norm(greedy_translation(policy, frames, view_states, instructions[w])
                                     - greedy_translation(policy, rendered[w], states[w, 1:], instructions[w]), axis=-1)

    for w in range(2):
        np.testing.assert_allclose(figures["imagined_mm"][w], moved(copied[w], w), atol=1e-6)
        np.testing.assert_allclose(figures["arm_fixed_mm"][w], moved(np.where(mask[w], rendered[w], copied[w]), w),
                                   atol=1e-6)
        np.testing.assert_allclose(figures["scene_fixed_mm"][w],
                                   moved(np.where(mask[w], copied[w], rendered[w]), w), atol=1e-6)
        # the imagined state is the copied start state (zeros), read with the rendered or the imagined frame
        copied_states = states[w, :1].repeat(3, 0)
        np.testing.assert_allclose(figures["state_imagined_mm"][w], moved(rendered[w], w, copied_states), atol=1e-6)
        np.testing.assert_allclose(figures["frame_and_state_mm"][w], moved(copied[w], w, copied_states), atol=1e-6)
    np.testing.assert_array_equal(figures["scene_fixed_mm"][1], 0.0)  # no arm in window 1: nothing imagined
    np.testing.assert_array_equal(figures["state_imagined_mm"][1], 0.0)  # window 1's state never moves
    np.testing.assert_allclose(figures["state_error_cm"], [[10.0, 10.0, 10.0], [0.0, 0.0, 0.0]], rtol=1e-5)
    assert (figures["state_imagined_mm"][0] > 0).any()
    assert (figures["imagined_mm"] > 0).any()


def test_clustered_mean_averages_episodes_before_the_spread():
    values = np.array([[1.0], [3.0], [5.0], [9.0]])
    mean, stderr = regions.clustered_mean(values, np.array([0, 0, 1, 1]))
    assert mean[0] == 4.5 and stderr[0] == pytest.approx(np.std([2.0, 7.0], ddof=1) / np.sqrt(2))
    assert np.isnan(regions.clustered_mean(values, np.zeros(4, int))[1][0])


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
    report = regions.main(["--world-model", str(model_path), "--policy", str(policy_path), "--data-dirs", str(data),
                           "--holdout-every", "2", "--windows", "3", "--horizon", "4", "--out", str(tmp_path / "out")])
    assert report["windows"] == 3 and len(report["imagined_mm"]) == 4 and len(report["imagined_mm_stderr"]) == 4
    assert len(report["frame_and_state_mm"]) == 4 and len(report["state_error_cm_stderr"]) == 4
    assert 1 <= report["episodes"] <= 2  # every second of the four files is held out
    assert 0.0 < report["arm_share"][0] < 1.0  # the painted WidowX covers part of the 16 px frame
    assert json.loads((tmp_path / "out" / "results.json").read_text())["horizon"] == 4
    assert "| 4 |" in (tmp_path / "out" / "results.md").read_text()
    with pytest.raises(SystemExit):
        regions.main(["--windows", "0"])
