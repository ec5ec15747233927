"""experiments/fid_regions.py: the regions it swaps, the arms it pastes, and the FID of each composite."""

import json

import numpy as np
import pytest

from experiments import fid_regions


class _ColumnArm:
    """A painter stand-in: the arm is a white 2-px column whose left edge is at ``4 + 10 * state[0]`` px."""

    def paint(self, states):
        states = np.asarray(states)
        mask = np.zeros((len(states), 12, 12), bool)
        for i, s in enumerate(states):
            left = int(round(4 + 10 * s[0]))
            mask[i, :, left:left + 2] = True
        return np.full(mask.shape + (3,), 255, np.uint8), mask


def _transitions(n=3):
    rng = np.random.default_rng(0)
    start = rng.integers(0, 100, (n, 12, 12, 3), dtype=np.uint8)
    truth = start.copy()
    truth[:, 8:, 9:] += 50  # something other than the arm moved in the bottom-right corner
    true_states = np.zeros((n, 7), np.float32)
    predicted_states = true_states.copy()
    predicted_states[:, 0] = 0.2  # the predicted arm stands 2 px to the right of the true one
    return start, truth, true_states, predicted_states


def _pixels(frames):  # an identity-like feature map: every pixel value
    return frames.reshape(len(frames), -1).astype(np.float64)


def test_the_regions_are_disjoint_cover_the_frame_and_follow_the_painted_arms():
    start, truth, true_states, predicted_states = _transitions()
    masks = fid_regions.regions(_ColumnArm(), start, truth, true_states, predicted_states)
    assert set(masks) == set(fid_regions.REGIONS)
    total = sum(m.astype(int) for m in masks.values())
    np.testing.assert_array_equal(total, 1)  # every pixel in exactly one region
    expected_arm = np.zeros((3, 12, 12, 1), bool)
    expected_arm[:, :, 4:8] = True  # columns 4-5 (true state) and 6-7 (predicted)
    np.testing.assert_array_equal(masks["arm"], expected_arm)
    np.testing.assert_array_equal(masks["arm_edge"][0, 0, :, 0], [c in (3, 8) for c in range(12)])
    # the bottom-right change, grown by 2 px, minus the arm and its edge
    moved = masks["moved_rest"][0, :, :, 0]
    assert moved[6:, 9:].all() and not moved[:6].any() and not moved[:, :9].any()


def test_each_row_is_the_fid_of_its_composite():
    from sitcom_gym.world_model.metrics import frechet_distance

    start, truth, true_states, predicted_states = _transitions()
    painter = _ColumnArm()
    predicted = np.clip(truth.astype(int) + 7, 0, 255).astype(np.uint8)
    result = fid_regions.fid_rows(start, truth, predicted, true_states, predicted_states, painter, _pixels,
                                  alphas=(0.0, 1.0))
    rows = result["rows"]
    real = _pixels(truth)
    assert rows["copy_input_frame"]["fid"] == pytest.approx(frechet_distance(real, _pixels(start)))
    assert rows["model"]["fid"] == pytest.approx(frechet_distance(real, _pixels(predicted)))
    assert rows["model"]["l1_255"] == pytest.approx(7.0)
    masks = fid_regions.regions(painter, start, truth, true_states, predicted_states)
    for name, mask in masks.items():
        composite = np.where(mask, truth, predicted)
        assert rows[f"model, true {name}"]["fid"] == pytest.approx(frechet_distance(real, _pixels(composite)))
    # the arm pasted at the true state: white columns 4-5 over the prediction; at alpha 1, columns 6-7
    for alpha, left in ((0.0, 4), (1.0, 6)):
        pasted = predicted.copy()
        pasted[:, :, left:left + 2] = 255
        row = rows[f"model, arm pasted at alpha {alpha:g}"]
        assert row["fid"] == pytest.approx(frechet_distance(real, _pixels(pasted)))
    assert rows["model, arm pasted at alpha 0"]["ee_error_mm"] == 0.0
    assert rows["model, arm pasted at alpha 1"]["ee_error_mm"] == pytest.approx(200.0)  # 0.2 m along x
    assert "ee_error_mm" not in rows["model"]
    floor = truth.copy()
    floor[:, :, 4:6] = 255
    assert rows["true frame, arm pasted at the true state"]["l1_255"] == pytest.approx(
        np.abs(floor.astype(float) - truth).mean())
    assert result["region_share"]["arm"] == pytest.approx(4 / 12)


def test_a_tiny_run_draws_table_2s_transitions_and_writes_its_report(tmp_path):
    from sitcom_gym.checkpoint_io import save_checkpoint
    from sitcom_gym.data.episodes import Episode, write_episode
    from sitcom_gym.world_model import ConvDynamicsModel, ConvFiLMConfig
    from sitcom_gym.world_model.data import dataset_files, load_episodes
    from sitcom_gym.world_model.evaluate import heldout_transitions, one_step_predictions

    rng = np.random.default_rng(1)
    for i in range(4):
        steps = 5
        states = np.tile(np.array([0.3, 0.0, 0.1, 0, 0, 0, 1.0], np.float32), (steps + 1, 1))
        states[:, 0] += np.linspace(0, 0.03, steps + 1)
        write_episode(tmp_path / "data" / f"episode_{i:06d}.hdf5", Episode(
            images=rng.integers(0, 256, (steps + 1, 16, 16, 3), dtype=np.uint8), states=states,
            actions=rng.uniform(-0.05, 0.05, (steps, 7)).astype(np.float32), rewards=np.zeros(steps, np.float32),
            reward_terms={"dense": np.zeros(steps, np.float32)}, flags={"is_success": np.zeros(steps, bool)},
            instruction="move", meta={"seed": i, "success": False}))
    model = ConvDynamicsModel(ConvFiLMConfig(image_size=16, patch_size=8, channels=8,
                                             encoder_blocks=1, middle_blocks=1, decoder_blocks=1, cond_dim=8)).eval()
    save_checkpoint(tmp_path / "wm.pt", model.checkpoint_state())
    report = fid_regions.main(["--world-model", str(tmp_path / "wm.pt"), "--data-dirs", str(tmp_path / "data"),
                               "--holdout-every", "2", "--transitions", "3", "--alphas", "0", "1", "--seed", "5",
                               "--out", str(tmp_path / "out")])
    # the same draw as Table 2's with that seed, and the untrained model copies its input frame
    data = load_episodes(dataset_files([str(tmp_path / "data")], 2, "heldout"), image_size=16)
    pairs, imgs, states, actions = heldout_transitions(data, 3, np.random.default_rng(5))
    assert report["transitions"] == 3 == len(pairs)
    rows = report["rows"]
    assert rows["copy_input_frame"]["l1_255"] == pytest.approx(np.abs(imgs[:, 0].astype(float) - imgs[:, 1]).mean())
    assert rows["model"]["l1_255"] == pytest.approx(rows["copy_input_frame"]["l1_255"], abs=0.05)
    frames, next_states = one_step_predictions(model, imgs[:, 0], states[:, 0], actions[:, 0], data.history(pairs))
    assert frames.shape == imgs[:, 1].shape and next_states.shape == states[:, 1].shape
    assert rows["model, arm pasted at alpha 0"]["ee_error_mm"] == 0.0
    text = (tmp_path / "out" / "results.md").read_text()
    assert "| model, arm pasted at alpha 1 |" in text and "| model, true arm |" in text
    assert json.loads((tmp_path / "out" / "results.json").read_text())["rows"] == rows
    with pytest.raises(SystemExit):
        fid_regions.main(["--transitions", "1"])
    with pytest.raises(SystemExit):
        fid_regions.main(["--alphas", "1.5"])
