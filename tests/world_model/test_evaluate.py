"""Evaluation helpers (drift table, strips, markdown) on synthetic episodes; FID is tested in test_metrics."""

import numpy as np
import pytest

from sitcom_gym.world_model.data import EpisodeArrays, split_files
from sitcom_gym.world_model.evaluate import COPY, _parse_models, drift, save_drift_plot, save_strip, to_markdown


def _data(n_eps=3, steps=8, size=32):
    rng = np.random.default_rng(0)
    return EpisodeArrays(
        images=[rng.integers(0, 256, (steps + 1, size, size, 3), dtype=np.uint8) for _ in range(n_eps)],
        states=[np.zeros((steps + 1, 7), np.float32) for _ in range(n_eps)],
        actions=[np.zeros((steps, 7), np.float32) for _ in range(n_eps)],
        names=[f"ep{i}" for i in range(n_eps)], success=[True] * n_eps)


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
