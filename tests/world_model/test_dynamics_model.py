"""DynamicsModel, the interface both architectures share: the step API, uint8 I/O and its checks,
the open-loop unroll, building and the lazy package exports."""

import subprocess
import sys

import numpy as np
import pytest
import torch

from sitcom_gym.world_model.dynamics import DynamicsModel, build_dynamics_model, load_packaged, unroll


def test_predict_shapes_dtypes_and_batching(tiny_model, frames):
    states = np.zeros((3, 7), np.float32)
    actions = np.full((3, 7), 0.01, np.float32)
    img, st = tiny_model.predict(frames, states, actions)
    assert img.shape == (3, 32, 32, 3) and img.dtype == np.uint8
    assert st.shape == (3, 7) and st.dtype == np.float32
    one_img, one_st = tiny_model.predict(frames[1], states[1], actions[1])
    assert one_img.shape == (32, 32, 3) and one_st.shape == (7,)
    # batched over candidates: entry 1 of the batch equals the single prediction
    np.testing.assert_array_equal(one_img, img[1])
    np.testing.assert_allclose(one_st, st[1], atol=1e-5)
    # deterministic
    img2, st2 = tiny_model.predict(frames, states, actions)
    np.testing.assert_array_equal(img, img2)
    np.testing.assert_array_equal(st, st2)


def test_step_is_the_forward_pass_clamped_and_predict_is_step_on_uint8(tiny_model, frames):
    x = tiny_model.frames_to_tensor(frames)
    state, action = torch.zeros(3, 7), torch.full((3, 7), 0.3)
    with torch.no_grad():
        torch.nn.init.normal_(tiny_model.patch_head.weight, std=5.0)  # frames far outside [0, 1]
        raw, raw_state = tiny_model(x, state, action)
        stepped, stepped_state = tiny_model.step(x, state, action)
    assert raw.min() < 0 and raw.max() > 1
    assert torch.equal(stepped, raw.clamp(0, 1)) and torch.equal(stepped_state, raw_state)
    img, st = tiny_model.predict(frames, state.numpy(), action.numpy())
    np.testing.assert_array_equal(img, tiny_model.tensor_to_frames(stepped))
    np.testing.assert_array_equal(st, stepped_state.numpy())


def test_predict_runs_in_eval_mode_and_restores_the_mode(tiny_model, frames):
    seen = []
    tiny_model.register_forward_pre_hook(lambda module, args: seen.append(module.training))
    tiny_model.train()
    tiny_model.predict(frames, np.zeros((3, 7)), np.zeros((3, 7)))
    assert seen == [False] and tiny_model.training


def test_action_changes_prediction(tiny_model, frames):
    states = np.zeros((1, 7), np.float32)
    _, a = tiny_model.predict(frames[:1], states, np.zeros((1, 7), np.float32))
    _, b = tiny_model.predict(frames[:1], states, np.full((1, 7), 0.05, np.float32))
    assert not np.allclose(a, b)


@pytest.mark.parametrize("bad, err", [
    (np.zeros((1, 64, 64, 3), np.uint8), ValueError),  # wrong frame size
    (np.zeros((1, 32, 32, 3), np.float32), TypeError),  # wrong dtype
    (np.zeros((1, 32, 32), np.uint8), ValueError),  # missing channel axis
])
def test_bad_frames_are_rejected(tiny_model, bad, err):
    with pytest.raises(err):
        tiny_model.predict(bad, np.zeros((1, 7), np.float32), np.zeros((1, 7), np.float32))


def test_bad_state_action_and_history_are_rejected(tiny_model, frames):
    states, actions = np.zeros((3, 7), np.float32), np.zeros((3, 7), np.float32)
    with pytest.raises(ValueError, match="Batch sizes differ"):
        tiny_model.predict(frames, states, np.zeros((2, 7)))
    with pytest.raises(ValueError, match="action"):
        tiny_model.predict(frames, states, np.zeros((3, 6)))
    with pytest.raises(ValueError, match="NaN"):
        tiny_model.predict(frames, np.full((3, 7), np.nan), actions)
    with pytest.raises(ValueError, match=r"history must have shape \(B, 17\)"):
        tiny_model.predict(frames, states, actions, np.zeros((3, 7), np.float32))
    with pytest.raises(ValueError, match="Batch sizes differ.*'history': 2"):
        tiny_model.predict(frames, states, actions, np.zeros((2, 17), np.float32))
    with pytest.raises(ValueError, match="history contains NaN"):
        tiny_model.predict(frames, states, actions, np.full((3, 17), np.nan, np.float32))
    with pytest.raises(ValueError, match="One frame needs one state"):
        tiny_model.predict(frames[0], states, actions[0])


def test_checkpoint_roundtrip_and_size_mismatch(tiny_model, frames, tmp_path):
    from sitcom_gym.checkpoint_io import save_checkpoint

    path = save_checkpoint(tmp_path / "m.pt", tiny_model.checkpoint_state())
    loaded = DynamicsModel.from_checkpoint(path, image_size=32)
    assert not loaded.training
    a = tiny_model.predict(frames, np.zeros((3, 7)), np.zeros((3, 7)))[0]
    b = loaded.predict(frames, np.zeros((3, 7)), np.zeros((3, 7)))[0]
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="trained on 32x32"):
        DynamicsModel.from_checkpoint(path, image_size=64)
    save_checkpoint(tmp_path / "other.pt", {"kind": "vla", "model": {}})
    with pytest.raises(ValueError, match="expected 'sitcom_dynamics'"):
        DynamicsModel.from_checkpoint(tmp_path / "other.pt")
    with pytest.raises(FileNotFoundError, match="No dynamics checkpoint"):
        DynamicsModel.from_checkpoint(tmp_path / "missing.pt")
    (tmp_path / "broken.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="corrupted"):
        DynamicsModel.from_checkpoint(tmp_path / "broken.pt")


def test_build_dispatches_on_the_config_type(conv_config):
    from sitcom_gym.world_model.config import PatchTransformerConfig
    from sitcom_gym.world_model.conv import ConvDynamicsModel
    from sitcom_gym.world_model.patch import PatchDynamicsModel

    assert type(build_dynamics_model(conv_config)) is ConvDynamicsModel
    assert type(build_dynamics_model(PatchTransformerConfig(image_size=32, dim=32, heads=2))) is PatchDynamicsModel
    with pytest.raises(TypeError, match="got dict"):
        build_dynamics_model({"arch": "conv_film"})


class RecordingModel(torch.nn.Module):
    """Wraps a model and records the frames and states it is fed."""

    def __init__(self, inner):
        super().__init__()
        self.inner, self.inputs, self.outputs = inner, [], []

    def forward(self, frames, state, action):
        self.inputs.append((frames.detach().clone(), state.detach().clone()))
        out = self.inner(frames, state, action)
        self.outputs.append((out[0].detach().clone(), out[1].detach().clone()))
        return out


def test_unroll_feeds_the_model_its_own_predictions(tiny_model):
    torch.manual_seed(1)
    frames0 = torch.rand(2, 3, 32, 32)
    state0 = torch.randn(2, 7)
    actions = torch.randn(2, 4, 7) * 0.05
    rec = RecordingModel(tiny_model)
    pred_frames, pred_states = unroll(rec, frames0, state0, actions, history=torch.ones(2, 17))
    assert pred_frames.shape == (2, 4, 3, 32, 32) and pred_states.shape == (2, 4, 7)
    assert len(rec.inputs) == 4
    torch.testing.assert_close(rec.inputs[0][0], frames0)
    for t in range(1, 4):
        prev_frames, prev_state = rec.outputs[t - 1]
        torch.testing.assert_close(rec.inputs[t][0], prev_frames.clamp(0, 1))  # own prediction, clamped
        torch.testing.assert_close(rec.inputs[t][1], prev_state)
        torch.testing.assert_close(pred_frames[:, t - 1], prev_frames)


def test_unroll_gradients_flow_through_every_step(tiny_model):
    tiny_model.train()
    frames0 = torch.rand(1, 3, 32, 32)
    actions = torch.randn(1, 3, 7, requires_grad=True)
    pred_frames, _ = unroll(tiny_model, frames0, torch.zeros(1, 7), actions)
    pred_frames[:, -1].sum().backward()
    assert actions.grad[0, 0].abs().sum() > 0  # the last frame depends on the first action


def test_unroll_rejects_mismatched_actions(tiny_model):
    with pytest.raises(ValueError, match="actions must be"):
        unroll(tiny_model, torch.rand(2, 3, 32, 32), torch.zeros(2, 7), torch.zeros(3, 4, 7))


def test_load_packaged_rejects_unknown_name():
    with pytest.raises(ValueError, match="Unknown packaged"):
        load_packaged("huge")


def test_the_package_exports_its_models_lazily():
    code = ("import sys, sitcom_gym, sitcom_gym.world_model as wm; assert 'torch' not in sys.modules; "
            "from sitcom_gym.world_model import WorldModelEnv, DynamicsModel, ConvFiLMConfig; "
            "from sitcom_gym.world_model.env import WorldModelEnv as direct; assert WorldModelEnv is direct; "
            "assert 'torch' in sys.modules and 'WorldModelEnv' in dir(wm)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    import sitcom_gym.world_model as wm

    with pytest.raises(AttributeError, match="has no attribute 'DynamicsConfig'"):
        wm.DynamicsConfig  # noqa: B018
