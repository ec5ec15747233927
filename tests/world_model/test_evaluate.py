"""Evaluation helpers (drift table, strips, markdown) on synthetic episodes; FID is tested in test_metrics."""

import numpy as np
import pytest
import torch

from sitcom_gym.world_model.data import EpisodeArrays, split_files
from sitcom_gym.world_model.evaluate import (
    COPY, _parse_models, drift, grasp_resolution, heldout_transitions, main, one_step_predictions, save_drift_plot,
    save_strip, table2, to_markdown)


def _data(n_eps=3, steps=8, size=32):
    rng = np.random.default_rng(0)
    return EpisodeArrays(
        images=[rng.integers(0, 256, (steps + 1, size, size, 3), dtype=np.uint8) for _ in range(n_eps)],
        states=[np.zeros((steps + 1, 7), np.float32) for _ in range(n_eps)],
        actions=[np.zeros((steps, 7), np.float32) for _ in range(n_eps)],
        names=[f"ep{i}" for i in range(n_eps)], success=[True] * n_eps)


def test_table2_scores_the_heldout_draw_and_copying(tiny_model):
    data = _data()
    result = table2({"tiny": tiny_model}, data, n=4, rng=np.random.default_rng(3))
    pairs, imgs, states, actions = heldout_transitions(data, 4, np.random.default_rng(3))
    assert result["transitions"] == 4 and len(np.unique(pairs, axis=0)) == 4 and imgs.shape == (4, 2, 32, 32, 3)
    rows = result["rows"]
    assert set(rows) == {COPY, "tiny"}
    assert rows[COPY]["l1_255"] == pytest.approx(np.abs(imgs[:, 0].astype(float) - imgs[:, 1]).mean())
    frames, next_states = one_step_predictions(tiny_model, imgs[:, 0], states[:, 0], actions[:, 0], data.history(pairs))
    assert frames.shape == (4, 32, 32, 3) and frames.dtype == np.uint8 and next_states.shape == (4, 7)
    assert rows["tiny"]["l1_255"] == pytest.approx(np.abs(frames.astype(float) - imgs[:, 1]).mean())
    # each row's FID and OFL are those of its predictions against the true next frames
    from sitcom_gym.world_model.metrics import InceptionFeatures, frechet_distance, optical_flow_loss

    features = InceptionFeatures(batch_size=32)
    real = features(imgs[:, 1])
    for name, predicted in ((COPY, imgs[:, 0]), ("tiny", frames)):
        assert rows[name]["fid"] == pytest.approx(frechet_distance(real, features(predicted)), rel=1e-6), name
        assert rows[name]["ofl"] == pytest.approx(optical_flow_loss(imgs[:, 0], imgs[:, 1], predicted), rel=1e-6), name
    assert rows[COPY]["fid"] != pytest.approx(rows["tiny"]["fid"])


def test_drift_strip_and_markdown(tiny_model, tmp_path):
    result, rollouts = drift({"tiny": tiny_model}, _data(), horizon=5, n_windows=4, rng=np.random.default_rng(0))
    errs = result["per_step_l1_255"]
    assert set(errs) == {COPY, "tiny"} and all(len(v) == 5 for v in errs.values())
    assert rollouts["tiny"].shape == (4, 5, 32, 32, 3) and rollouts["tiny"].dtype == np.uint8
    # the copy baseline's error at step l is the mean |frame_l - frame_0| of the windows
    true = rollouts["true"].astype(np.float32)
    np.testing.assert_allclose(errs[COPY][2], np.abs(true[:, 3] - true[:, 0]).mean(), rtol=1e-5)
    save_drift_plot(result, tmp_path / "drift.png")
    save_strip(rollouts, tmp_path / "strip.png", tmp_path / "strip.mp4", every=2, scale=1)
    import cv2

    strip = cv2.imread(str(tmp_path / "strip.png"))
    assert strip.shape == (2 * 32, 3 * 32, 3)  # rows: true, tiny; columns: steps 0, 2, 4
    assert (tmp_path / "drift.png").stat().st_size > 0 and (tmp_path / "strip.mp4").stat().st_size > 0
    md = to_markdown({"table2": {"transitions": 2, "rows": {"tiny": {"fid": 1.0, "ofl": 0.5, "l1_255": 2.0}}},
                      "drift": result})
    assert "| tiny | 1.00 | 0.500 | 2.00 |" in md and md.count("\n| ") >= 1 + 5


def test_split_and_model_args():
    train, held = split_files([f"f{i}" for i in range(10)], 5)
    assert held == ["f4", "f9"] and len(train) == 8
    assert split_files(["a", "b"], 0) == (["a", "b"], [])
    assert _parse_models(["a=x.pt", "b=y.pt"]) == {"a": "x.pt", "b": "y.pt"}
    with pytest.raises(ValueError, match="name=path"):
        _parse_models(["x.pt"])


class _OpeningModel(torch.nn.Module):
    """Copies the frame; the opening becomes ``closed_at`` when told to close, else stays."""

    def __init__(self, closed_at: float):
        super().__init__()
        self.closed_at = closed_at

    def forward(self, frames, state, action):
        state = state.clone()
        state[:, 6] = torch.where(action[:, 6] < 0, torch.full_like(state[:, 6], self.closed_at), state[:, 6])
        return frames, state


def test_grasp_resolution_compares_imagined_and_recorded_openings():
    data = _data(n_eps=2, steps=8)
    for e, opening_after in enumerate(([0.4, 0.4, 0.02, 0.02], [0.01, 0.01, 0.01, 0.01])):
        data.actions[e][:, 6] = 1.0
        data.actions[e][3:, 6] = -1.0  # close at step 3
        data.states[e][:, 6] = 1.0
        data.states[e][4:8, 6] = opening_after  # ep 0 grasps, then the object slips out; ep 1 closes on nothing
        data.states[e][8, 6] = opening_after[-1]
    models = {"holds": _OpeningModel(0.5), "empty": _OpeningModel(0.0)}
    result = grasp_resolution(models, data, steps=3)
    assert result["events"] == 2
    assert result["holds"] == [0.5, 0.5, 0.0, 0.0]
    assert result["rows"]["holds"]["agreement"] == [0.5, 0.5, 0.0, 0.0]
    assert result["rows"]["holds"]["false_grasp"] == [0.5, 0.5, 1.0, 1.0]
    assert result["rows"]["empty"]["agreement"] == [0.5, 0.5, 1.0, 1.0]
    assert result["rows"]["empty"]["missed_grasp"] == [0.5, 0.5, 0.0, 0.0]
    md = to_markdown({"table2": {"transitions": 0, "rows": {}}, "drift": {"windows": 0, "horizon": 0,
                      "per_step_l1_255": {}}, "grasp": result})
    assert "| 2 | 0.000 | 0.000 / 1.000 / 0.000 | 1.000 / 0.000 / 0.000 |" in md
    with pytest.raises(ValueError, match="closes its gripper with 5 steps"):
        grasp_resolution(models, data, steps=5)


def test_negative_grasp_steps_are_refused(capsys):
    with pytest.raises(SystemExit):
        main(["--model", "a=x.pt", "--grasp-steps", "-1"])
    assert "--grasp-steps must be >= 0, got -1" in capsys.readouterr().err
