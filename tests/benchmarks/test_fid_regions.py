"""benchmarks/fid_regions.py: the regions it swaps, the arms it pastes, and the FID of each composite."""

import numpy as np
import pytest

from benchmark_loader import load_benchmark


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
    fid_regions = load_benchmark("fid_regions")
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
    fid_regions = load_benchmark("fid_regions")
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
    assert result["paste_ee_error_mm"] == pytest.approx({"0": 0.0, "1": 200.0})  # 0.2 m along x
    floor = truth.copy()
    floor[:, :, 4:6] = 255
    assert rows["true frame, arm pasted at the true state"]["l1_255"] == pytest.approx(
        np.abs(floor.astype(float) - truth).mean())
    assert result["region_share"]["arm"] == pytest.approx(4 / 12)
