"""PatchDynamicsModel: shapes, dtypes, determinism, input checks, checkpoints, the DAgger unroll."""

import numpy as np
import pytest
import torch

from sitcom_gym.catalog import HISTORY_DIM
from sitcom_gym.world_model.dynamics import (
    DynamicsConfig, PatchDynamicsModel, load_packaged, unroll)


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


def test_action_changes_prediction(tiny_model, frames):
    states = np.zeros((1, 7), np.float32)
    _, a = tiny_model.predict(frames[:1], states, np.zeros((1, 7), np.float32))
    _, b = tiny_model.predict(frames[:1], states, np.full((1, 7), 0.05, np.float32))
    assert not np.allclose(a, b)


def test_identity_init_predicts_input_frame(frames):
    model = PatchDynamicsModel(DynamicsConfig(image_size=32, patch_size=8, dim=32, heads=2,
                                              encoder_layers=1, decoder_layers=1))
    img, st = model.predict(frames, np.ones((3, 7), np.float32), np.zeros((3, 7), np.float32))
    np.testing.assert_array_equal(img, frames)
    np.testing.assert_allclose(st, 1.0)


def test_composite_mask_gates_the_residual(tiny_model, frames):
    """A closed mask leaves every pixel as it was, whatever the residual head predicts."""
    state, action = np.zeros((3, 7), np.float32), np.ones((3, 7), np.float32)
    assert tiny_model.config.composite
    moved = tiny_model.predict(frames, state, action)[0]
    assert np.abs(moved.astype(int) - frames).max() > 0  # the fixture's residual head is not zero
    with torch.no_grad():
        tiny_model.mask_head.bias.fill_(-50.0)
        tiny_model.mask_head.weight.zero_()
    np.testing.assert_array_equal(tiny_model.predict(frames, state, action)[0], frames)


def test_checkpoint_from_before_the_mask_loads_without_it(frames):
    config = DynamicsConfig(image_size=32, patch_size=8, dim=32, heads=2, encoder_layers=1, decoder_layers=1,
                            composite=False)
    old = PatchDynamicsModel(config).eval()
    torch.nn.init.normal_(old.patch_head.weight, std=0.05)
    state = old.checkpoint_state()
    del state["config"]["composite"]  # as written by the first release
    loaded = PatchDynamicsModel.from_checkpoint(state)
    assert loaded.mask_head is None and not loaded.config.composite
    args = (frames, np.zeros((3, 7)), np.ones((3, 7)))
    np.testing.assert_array_equal(loaded.predict(*args)[0], old.predict(*args)[0])


def test_parameter_count_is_a_few_million_at_most():
    assert 1e5 < PatchDynamicsModel(DynamicsConfig()).num_parameters() < 3e6


@pytest.mark.parametrize("bad, err", [
    (np.zeros((1, 64, 64, 3), np.uint8), ValueError),  # wrong frame size
    (np.zeros((1, 32, 32, 3), np.float32), TypeError),  # wrong dtype
    (np.zeros((1, 32, 32), np.uint8), ValueError),  # missing channel axis
])
def test_bad_frames_are_rejected(tiny_model, bad, err):
    with pytest.raises(err):
        tiny_model.predict(bad, np.zeros((1, 7), np.float32), np.zeros((1, 7), np.float32))


def test_bad_state_action_are_rejected(tiny_model, frames):
    with pytest.raises(ValueError, match="Batch sizes differ"):
        tiny_model.predict(frames, np.zeros((3, 7)), np.zeros((2, 7)))
    with pytest.raises(ValueError, match="action"):
        tiny_model.predict(frames, np.zeros((3, 7)), np.zeros((3, 6)))
    with pytest.raises(ValueError, match="NaN"):
        tiny_model.predict(frames, np.full((3, 7), np.nan), np.zeros((3, 7)))


def test_config_validation():
    with pytest.raises(ValueError, match="multiple of patch_size"):
        PatchDynamicsModel(DynamicsConfig(image_size=30, patch_size=8))


def test_checkpoint_roundtrip_and_size_mismatch(tiny_model, frames, tmp_path):
    from sitcom_gym.trainers.common import save_checkpoint

    path = save_checkpoint(tmp_path / "m.pt", tiny_model.checkpoint_state())
    loaded = PatchDynamicsModel.from_checkpoint(path, image_size=32)
    a = tiny_model.predict(frames, np.zeros((3, 7)), np.zeros((3, 7)))[0]
    b = loaded.predict(frames, np.zeros((3, 7)), np.zeros((3, 7)))[0]
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="trained on 32x32"):
        PatchDynamicsModel.from_checkpoint(path, image_size=64)
    save_checkpoint(tmp_path / "other.pt", {"kind": "vla", "model": {}})
    with pytest.raises(ValueError, match="expected 'sitcom_dynamics'"):
        PatchDynamicsModel.from_checkpoint(tmp_path / "other.pt")
    with pytest.raises(FileNotFoundError):
        PatchDynamicsModel.from_checkpoint(tmp_path / "missing.pt")
    (tmp_path / "broken.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="corrupted"):
        PatchDynamicsModel.from_checkpoint(tmp_path / "broken.pt")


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
    pred_frames, pred_states = unroll(rec, frames0, state0, actions)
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


# ---------------------------------------------------------------------- the conv_film architecture
CONV = dict(arch="conv_film", image_size=32, patch_size=4, channels=8, encoder_blocks=1, middle_blocks=1,
            decoder_blocks=1, cond_dim=16)


def _moved_conv_model():
    from sitcom_gym.world_model.dynamics import ConvDynamicsModel

    torch.manual_seed(0)
    model = ConvDynamicsModel(DynamicsConfig(**CONV))
    torch.nn.init.normal_(model.head.weight, std=0.05)  # away from the identity init
    torch.nn.init.normal_(model.state_head[-1].weight, std=0.05)
    for block in [*model.encoder, *model.middle, *model.decoder]:  # FiLM starts at zero: no conditioning
        torch.nn.init.normal_(block.film.weight, std=0.5)
    return model.eval()


def _checkpoint_before(field: str):
    """A moved conv model and its checkpoint as written before the config ``field`` existed."""
    model = _moved_conv_model()
    state = model.checkpoint_state()
    del state["config"][field]
    return model, state


def test_conv_model_starts_as_the_identity(frames):
    from sitcom_gym.world_model.dynamics import ConvDynamicsModel

    model = ConvDynamicsModel(DynamicsConfig(**CONV))
    img, st = model.predict(frames, np.ones((3, 7), np.float32), np.zeros((3, 7), np.float32))
    np.testing.assert_array_equal(img, frames)
    np.testing.assert_allclose(st, 1.0)


def test_conv_model_is_batched_deterministic_and_action_conditioned(frames):
    model = _moved_conv_model()
    states = np.zeros((3, 7), np.float32)
    img, st = model.predict(frames, states, np.full((3, 7), 0.02, np.float32))
    one_img, one_st = model.predict(frames[1], states[1], np.full(7, 0.02, np.float32))
    np.testing.assert_array_equal(one_img, img[1])
    np.testing.assert_allclose(one_st, st[1], atol=1e-5)
    other_img, other_st = model.predict(frames, states, np.full((3, 7), -0.05, np.float32))
    assert not np.array_equal(img, other_img) and not np.allclose(st, other_st)


def test_conv_checkpoint_loads_as_its_own_architecture(frames, tmp_path):
    from sitcom_gym.checkpoint_io import save_checkpoint
    from sitcom_gym.world_model.dynamics import ConvDynamicsModel, DynamicsModel

    model = _moved_conv_model()
    save_checkpoint(tmp_path / "conv.pt", model.checkpoint_state())
    loaded = PatchDynamicsModel.from_checkpoint(tmp_path / "conv.pt", image_size=32)  # any subclass dispatches
    assert type(loaded) is ConvDynamicsModel and isinstance(loaded, DynamicsModel)
    args = (frames, np.zeros((3, 7)), np.ones((3, 7)) * 0.01)
    np.testing.assert_array_equal(loaded.predict(*args)[0], model.predict(*args)[0])


def test_checkpoint_from_before_the_arch_field_is_a_patch_transformer(frames):
    old = PatchDynamicsModel(DynamicsConfig(image_size=32, patch_size=8, dim=32, heads=2, encoder_layers=1,
                                            decoder_layers=1)).eval()
    state = old.checkpoint_state()
    del state["config"]["arch"]
    for name in ("channels", "encoder_blocks", "middle_blocks", "decoder_blocks", "cond_dim"):
        del state["config"][name]
    assert type(PatchDynamicsModel.from_checkpoint(state)) is PatchDynamicsModel


def test_bad_architectures_are_named():
    from sitcom_gym.world_model.dynamics import ConvDynamicsModel, build_dynamics_model

    with pytest.raises(ValueError, match="'unet3d'"):
        build_dynamics_model(DynamicsConfig(arch="unet3d"))
    with pytest.raises(ValueError, match="must be even"):
        build_dynamics_model(DynamicsConfig(arch="conv_film", image_size=24, patch_size=8))
    with pytest.raises(ValueError, match="needs arch 'conv_film'"):
        ConvDynamicsModel(DynamicsConfig(arch="patch_transformer"))
    state = _moved_conv_model().checkpoint_state()
    state["config"]["wings"] = 2
    with pytest.raises(ValueError, match="wings"):
        PatchDynamicsModel.from_checkpoint(state)


# ---------------------------------------------------------------------- the flow head of conv_film
def test_flow_head_warps_the_input_frame_by_its_displacement():
    from sitcom_gym.world_model.dynamics import ConvDynamicsModel

    model = ConvDynamicsModel(DynamicsConfig(**CONV, flow=True)).eval()
    p = CONV["patch_size"]
    with torch.no_grad():
        model.flow_head.bias[: p * p] = 1.0  # dx = +1 px everywhere, dy = 0
    frames = torch.rand(2, 3, 32, 32)
    out, _ = model(frames, torch.zeros(2, 7), torch.zeros(2, 7))
    # each pixel reads its right-hand neighbour (the change is zero and its mask nearly closed)
    torch.testing.assert_close(out[..., :-1], frames[..., 1:], atol=1e-5, rtol=0)
    torch.testing.assert_close(out[..., -1], frames[..., -1], atol=1e-5, rtol=0)  # border


def test_add_flow_keeps_a_checkpoints_predictions_and_learns_the_warp(frames):
    from sitcom_gym.world_model.dynamics import DynamicsModel

    model, state = _checkpoint_before("flow")
    assert DynamicsModel.from_checkpoint(state).flow_head is None
    flowed = DynamicsModel.from_checkpoint(state, add_flow=True)
    assert flowed.config.flow and flowed.flow_head is not None
    args = (frames, np.zeros((3, 7)), np.ones((3, 7)) * 0.01)
    np.testing.assert_allclose(flowed.predict(*args)[0].astype(int), model.predict(*args)[0].astype(int), atol=1)
    # the zero-initialised flow head gets a gradient from the frame loss
    x = torch.rand(2, 3, 32, 32)
    out, _ = flowed.train()(x, torch.zeros(2, 7), torch.full((2, 7), 0.01))
    (out - torch.roll(x, 1, dims=-1)).abs().mean().backward()
    assert flowed.flow_head.weight.grad.abs().sum() > 0
    # a flow checkpoint reloads with its head, with or without add_flow
    again = DynamicsModel.from_checkpoint(flowed.checkpoint_state(), add_flow=True)
    torch.testing.assert_close(again.flow_head.weight, flowed.flow_head.weight)


def test_flow_is_a_conv_film_option():
    from sitcom_gym.world_model.dynamics import build_dynamics_model

    with pytest.raises(ValueError, match="flow is a conv_film option"):
        build_dynamics_model(DynamicsConfig(image_size=32, patch_size=8, dim=32, heads=2, flow=True))


# ---------------------------------------------------------------------- painting the arm
ARM_STATES = np.array([[0.25, 0.0, 0.16, 0, 0, 0, 1.0], [0.35, 0.1, 0.05, 0, 0, 0.4, 0.2],
                       [0.2, -0.1, 0.1, 0, 0, 0, 0.6]], np.float32)


def test_painting_model_pastes_the_arm_at_the_predicted_state_over_the_learned_frame(frames):
    import copy

    from sitcom_gym.envs.arm_painter import ArmPainter

    learned = _moved_conv_model()
    painted = copy.deepcopy(learned)
    painted.config = DynamicsConfig(**CONV, paint_arm="sim")
    actions = np.full((3, 7), 0.01, np.float32)
    img, state = painted.predict(frames, ARM_STATES, actions)
    plain_img, plain_state = learned.predict(frames, ARM_STATES, actions)
    np.testing.assert_array_equal(state, plain_state)  # painting never changes the predicted state
    rgb, mask = ArmPainter("sim", 32).paint(state)
    assert mask.any() and (~mask).any()
    np.testing.assert_array_equal(img[mask], rgb[mask])
    np.testing.assert_array_equal(img[~mask], plain_img[~mask])
    # The painter is not pickled with the model: a copy builds its own and paints the same.
    np.testing.assert_array_equal(copy.deepcopy(painted).predict(frames, ARM_STATES, actions)[0], img)


def test_painted_pixels_carry_no_gradient(frames):
    model = _moved_conv_model().train()
    model.config = DynamicsConfig(**CONV, paint_arm="sim")
    x, state = model.frames_to_tensor(frames), torch.from_numpy(ARM_STATES)
    out, next_state = model(x, state, torch.zeros(3, 7))
    _, mask = model._arm_painter.paint(next_state.detach().numpy())  # the pixels forward painted
    arm = torch.from_numpy(mask).unsqueeze(1).expand_as(out)
    (out * arm).sum().backward(retain_graph=True)
    assert all(p.grad is None or not p.grad.any() for p in model.parameters())
    (out * ~arm).sum().backward()
    assert model.head.weight.grad.abs().sum() > 0


def test_paint_arm_is_validated_saved_and_overridable(frames, tmp_path):
    from sitcom_gym.checkpoint_io import save_checkpoint
    from sitcom_gym.world_model.dynamics import DynamicsModel

    with pytest.raises(ValueError, match="paint_arm.*'mars'"):
        DynamicsConfig(**CONV, paint_arm="mars").validate()
    model = _moved_conv_model()
    save_checkpoint(tmp_path / "learned.pt", model.checkpoint_state())
    assert DynamicsModel.from_checkpoint(tmp_path / "learned.pt").config.paint_arm == ""
    turned_on = DynamicsModel.from_checkpoint(tmp_path / "learned.pt", paint_arm="sim")
    save_checkpoint(tmp_path / "painted.pt", turned_on.checkpoint_state())
    assert DynamicsModel.from_checkpoint(tmp_path / "painted.pt").config.paint_arm == "sim"
    with pytest.raises(ValueError, match="'mars'"):
        DynamicsModel.from_checkpoint(tmp_path / "learned.pt", paint_arm="mars")


# ---------------------------------------------------------------------- reading the painted arm
def test_arm_input_blends_the_painted_arm_by_a_learned_gate(frames):
    from sitcom_gym.world_model.dynamics import DynamicsModel

    model, state = _checkpoint_before("arm_input")
    assert DynamicsModel.from_checkpoint(state).arm_merge is None
    reading = DynamicsModel.from_checkpoint(state, arm_input="sim")
    assert reading.config.arm_input == "sim" and reading.arm_gate is not None
    actions = np.full((3, 7), 0.01, np.float32)
    img, next_state = reading.predict(frames, ARM_STATES, actions)
    plain_img, plain_state = model.predict(frames, ARM_STATES, actions)
    np.testing.assert_array_equal(next_state, plain_state)  # the state head does not read the arm
    rgb, mask = reading._arm_painter.paint(next_state)
    assert mask.any() and (~mask).any()
    # at the start: the checkpoint's frame off the arm, half of it and half the painted arm on it
    np.testing.assert_array_equal(img[~mask], plain_img[~mask])
    mean = (plain_img[mask].astype(float) + rgb[mask]) / 2
    assert np.abs(img[mask] - mean).max() <= 1.0
    # the frame loss reaches the input and the gate
    x = reading.frames_to_tensor(frames)
    out, _ = reading.train()(x, torch.from_numpy(ARM_STATES), torch.from_numpy(actions))
    out.mean().backward()
    assert reading.arm_merge.weight.grad.abs().sum() > 0 and reading.arm_gate.weight.grad.abs().sum() > 0
    # a shut gate leaves the network's own frame, an open one shows the painted arm
    with torch.no_grad():
        reading.arm_gate.bias.fill_(-30.0)
    np.testing.assert_array_equal(reading.predict(frames, ARM_STATES, actions)[0], plain_img)
    with torch.no_grad():
        reading.arm_gate.bias.fill_(30.0)
    np.testing.assert_array_equal(reading.predict(frames, ARM_STATES, actions)[0][mask], rgb[mask])
    # an arm_input checkpoint reloads with its weights, with or without the same override
    for override in ("sim", None):
        again = DynamicsModel.from_checkpoint(reading.checkpoint_state(), arm_input=override)
        assert again.config.arm_input == "sim"
        torch.testing.assert_close(again.arm_gate.bias, reading.arm_gate.bias)
        torch.testing.assert_close(again.arm_merge.weight, reading.arm_merge.weight)
    with pytest.raises(ValueError, match="reads the arm of the 'sim' domain; arm_input 'bridge' cannot replace it"):
        DynamicsModel.from_checkpoint(reading.checkpoint_state(), arm_input="bridge")


def test_arm_input_is_validated():
    from sitcom_gym.world_model.dynamics import DynamicsModel

    with pytest.raises(ValueError, match="arm_input.*'mars'"):
        DynamicsConfig(**CONV, arm_input="mars").validate()
    with pytest.raises(ValueError, match="arm_input 'sim' and paint_arm 'sim' exclude each other"):
        DynamicsConfig(**CONV, arm_input="sim", paint_arm="sim").validate()
    with pytest.raises(ValueError, match="arm_input is a conv_film option"):
        PatchDynamicsModel(DynamicsConfig(image_size=32, patch_size=8, dim=32, heads=2, arm_input="sim"))
    patch = PatchDynamicsModel(DynamicsConfig(image_size=32, patch_size=8, dim=32, heads=2))
    with pytest.raises(ValueError, match="arm_input is a conv_film option"):
        DynamicsModel.from_checkpoint(patch.checkpoint_state(), arm_input="sim")


# ---------------------------------------------------------------------- the background frame
def test_background_is_recalled_through_a_learned_gate(frames):
    from sitcom_gym.world_model.dynamics import DynamicsModel

    model, state = _checkpoint_before("background")
    assert DynamicsModel.from_checkpoint(state).background_gate is None
    recalling = DynamicsModel.from_checkpoint(state, add_background=True)
    assert recalling.config.background and not recalling.has_background  # measured by the trainer
    args = (frames, np.zeros((3, 7), np.float32), np.full((3, 7), 0.01, np.float32))
    with pytest.raises(ValueError, match="background frame is unset: call set_background"):
        recalling.predict(*args)
    scenes = np.stack([frames[0]] * 3 + [frames[1]] * 2)  # the median frame is frames[0]
    recalling.set_background(scenes)
    assert recalling.has_background
    np.testing.assert_array_equal(recalling.tensor_to_frames(recalling.background), frames[:1])
    plain_img, plain_state = model.predict(*args)
    img, next_state = recalling.predict(*args)
    np.testing.assert_array_equal(next_state, plain_state)
    # nearly shut at the start: within 2% of the way from the checkpoint's frame to the background
    gap = np.abs(plain_img.astype(float) - frames[:1])
    assert (np.abs(img.astype(float) - plain_img) <= 0.02 * gap + 1.0).all()
    # the frame loss reaches the background's input and its gate
    out, _ = recalling.train()(recalling.frames_to_tensor(frames), torch.zeros(3, 7), torch.full((3, 7), 0.01))
    out.mean().backward()
    assert recalling.background_stem.weight.grad.abs().sum() > 0
    assert recalling.background_gate.weight.grad.abs().sum() > 0
    # an open gate shows the background, a shut one the network's own frame
    with torch.no_grad():
        recalling.background_gate.bias.fill_(30.0)
    np.testing.assert_array_equal(recalling.predict(*args)[0], np.repeat(frames[:1], 3, axis=0))
    with torch.no_grad():
        recalling.background_gate.bias.fill_(-30.0)
        recalling.background_stem.weight.zero_()
    np.testing.assert_array_equal(recalling.predict(*args)[0], plain_img)
    # the background travels with the checkpoint
    again = DynamicsModel.from_checkpoint(recalling.checkpoint_state())
    assert again.has_background
    torch.testing.assert_close(again.background, recalling.background)


def test_the_painted_arm_is_blended_over_the_recalled_background(frames):
    from sitcom_gym.world_model.dynamics import DynamicsModel

    model = DynamicsModel.from_checkpoint(_moved_conv_model().checkpoint_state(), arm_input="sim", add_background=True)
    model.set_background(frames[2:])
    with torch.no_grad():  # both gates wide open: the arm where it is painted, the background elsewhere
        model.arm_gate.bias.fill_(30.0)
        model.background_gate.bias.fill_(30.0)
    img, next_state = model.predict(frames, ARM_STATES, np.full((3, 7), 0.01, np.float32))
    rgb, mask = model._arm_painter.paint(next_state)
    assert mask.any() and (~mask).any()
    np.testing.assert_array_equal(img[mask], rgb[mask])
    np.testing.assert_array_equal(img[~mask], np.repeat(frames[2:], 3, axis=0)[~mask])


@pytest.mark.parametrize("field", ["background", "history"])
def test_the_patch_transformer_refuses_conv_film_inputs(field):
    from sitcom_gym.world_model.dynamics import DynamicsModel

    with pytest.raises(ValueError, match=f"{field} is a conv_film option"):
        PatchDynamicsModel(DynamicsConfig(image_size=32, patch_size=8, dim=32, heads=2, **{field: True}))
    patch = PatchDynamicsModel(DynamicsConfig(image_size=32, patch_size=8, dim=32, heads=2))
    with pytest.raises(ValueError, match=f"{field} is a conv_film option"):
        DynamicsModel.from_checkpoint(patch.checkpoint_state(), **{f"add_{field}": True})


def test_background_is_validated(frames):
    from sitcom_gym.world_model.dynamics import ConvDynamicsModel

    with pytest.raises(ValueError, match="has no background"):
        _moved_conv_model().set_background(frames)
    recalling = ConvDynamicsModel(DynamicsConfig(**CONV, background=True))
    with pytest.raises(ValueError, match=r"shape \(B, 32, 32, 3\)"):
        recalling.set_background(np.zeros((2, 16, 16, 3), np.uint8))
    with pytest.raises(ValueError, match="at least one frame"):
        recalling.set_background(np.zeros((0, 32, 32, 3), np.uint8))


# ---------------------------------------------------------------------- the previous step (history)
def _history_model():
    """A moved conv model that reads history, its history input moved away from the zero start."""
    from sitcom_gym.world_model.dynamics import DynamicsModel

    model, state = _checkpoint_before("history")
    reading = DynamicsModel.from_checkpoint(state, add_history=True)
    return model, reading


def test_add_history_keeps_a_checkpoints_predictions_until_it_learns(frames):
    from sitcom_gym.world_model.dynamics import DynamicsModel

    model, state = _checkpoint_before("history")
    assert not DynamicsModel.from_checkpoint(state).reads_history
    reading = DynamicsModel.from_checkpoint(state, add_history=True)
    assert reading.reads_history and not model.reads_history
    states, actions = np.zeros((3, 7), np.float32), np.full((3, 7), 0.01, np.float32)
    history = np.random.default_rng(0).normal(0, 0.03, (3, HISTORY_DIM)).astype(np.float32)
    plain = model.predict(frames, states, actions)
    for given in (None, history):  # zero-initialised: the checkpoint's prediction, whatever the history
        img, next_state = reading.predict(frames, states, actions, given)
        np.testing.assert_array_equal(img, plain[0])
        np.testing.assert_allclose(next_state, plain[1], atol=1e-6)
    # the state loss reaches the history input
    _, predicted = reading.train()(reading.frames_to_tensor(frames), torch.zeros(3, 7), torch.from_numpy(actions),
                                   torch.from_numpy(history))
    predicted.sum().backward()
    assert reading.history_in.weight.grad.abs().sum() > 0
    with torch.no_grad():
        torch.nn.init.normal_(reading.history_in.weight, std=0.5)
    moved = reading.eval().predict(frames, states, actions, history)[1]
    assert not np.allclose(moved, plain[1])
    # no history (an episode's first step) is a zero history, whatever the trained weights; a model
    # without the input ignores it
    np.testing.assert_allclose(reading.predict(frames, states, actions)[1],
                               reading.predict(frames, states, actions, np.zeros((3, HISTORY_DIM), np.float32))[1],
                               atol=1e-6)
    np.testing.assert_array_equal(model.predict(frames, states, actions, history)[1], plain[1])
    # the history input travels with the checkpoint
    again = DynamicsModel.from_checkpoint(reading.checkpoint_state())
    np.testing.assert_array_equal(again.predict(frames, states, actions, history)[1], moved)


def test_unroll_hands_each_step_the_previous_action_and_predicted_state_change(frames):
    from sitcom_gym.world_model.dynamics import advance_target, previous_step

    _, model = _history_model()
    with torch.no_grad():
        torch.nn.init.normal_(model.history_in.weight, std=0.5)
    seen = []
    real_forward = model.forward

    def recording(frames, state, action, history=None):
        seen.append(None if history is None else history.clone())
        return real_forward(frames, state, action, history)

    model.forward = recording
    start = torch.full((3, HISTORY_DIM), 0.01)
    actions = torch.randn(3, 4, 7) * 0.03
    state0 = torch.zeros(3, 7)
    with torch.no_grad():
        _, states = unroll(model, model.frames_to_tensor(frames), state0, actions, history=start)
    torch.testing.assert_close(seen[0], start)
    before = torch.cat([state0[:, None], states], 1)
    for t in range(1, 4):
        expected = previous_step(actions[:, t - 1], before[:, t - 1], before[:, t], seen[t - 1])
        torch.testing.assert_close(seen[t], expected)
    torch.testing.assert_close(seen[1][:, 7:14], states[:, 0] - state0)
    # the controller's target, start offset 0.01 from the end effector, moved by the first action
    torch.testing.assert_close(seen[1][:, 14:], advance_target(state0[:, :3] + 0.01, actions[:, 0]) - states[:, 0, :3])


def test_the_proprio_mlp_predicts_the_pose_and_the_frame_the_opening(frames):
    from sitcom_gym.world_model.dynamics import DynamicsModel

    with pytest.raises(ValueError, match="proprio_hidden must be 0, or > 0 for a conv_film model with history"):
        DynamicsConfig(arch="conv_film", patch_size=4, proprio_hidden=8).validate()
    _, reading = _history_model()
    with torch.no_grad():
        torch.nn.init.normal_(reading.history_in.weight, std=0.5)
    model = DynamicsModel.from_checkpoint(reading.checkpoint_state(), add_proprio=16)
    assert model.config.proprio_hidden == 16
    rng = np.random.default_rng(0)
    states, actions = rng.normal(0, 0.1, (3, 7)).astype(np.float32), rng.normal(0, 0.02, (3, 7)).astype(np.float32)
    history = rng.normal(0, 0.02, (3, HISTORY_DIM)).astype(np.float32)
    full = model.predict(frames, states, actions, history)[1]
    with torch.no_grad():
        alone = model.proprio_step(*(torch.from_numpy(x) for x in (states, actions, history))).numpy()
    # the pose is the MLP's, whatever the frame; the opening is the state head's, as without the MLP
    np.testing.assert_allclose(full[:, :6], alone[:, :6], atol=1e-6)
    np.testing.assert_allclose(model.predict(255 - frames, states, actions, history)[1][:, :6], full[:, :6], atol=1e-6)
    np.testing.assert_allclose(full[:, 6], reading.predict(frames, states, actions, history)[1][:, 6], atol=1e-6)
    np.testing.assert_array_equal(alone[:, 6], states[:, 6])
    # it reads the controller target's offset
    shifted = history.copy()
    shifted[:, 14:] += 0.02
    assert not np.allclose(model.predict(frames, states, actions, shifted)[1][:, :6], full[:, :6])
    # it travels with the checkpoint; a model without it says so
    again = DynamicsModel.from_checkpoint(model.checkpoint_state())
    np.testing.assert_array_equal(again.predict(frames, states, actions, history)[1], full)
    with pytest.raises(ValueError, match="config.proprio_hidden is 0"):
        reading.proprio_step(torch.zeros(1, 7), torch.zeros(1, 7))


def test_controller_targets_follow_the_env_through_both_clips():
    from sitcom_gym.envs import WidowXEnv

    from sitcom_gym.world_model.dynamics import controller_targets

    env = WidowXEnv("put_carrot_on_plate", image_size=16)
    try:
        obs, _ = env.reset(seed=0)
        states, actions, held = [obs["state"]], [], [env.controller_target()[0]]
        # an over-limit step (the action bound clips it), then pushes until the workspace clips the target
        for action in [[0.2, 0, 0, 0, 0, 0, 1]] + [[0, 0, -0.05, 0, 0, 0, 1]] * 6 + [[0.01, -0.02, 0.03, 0, 0, 0, -1]]:
            actions.append(np.array(action, np.float32))
            obs, *_ = env.step(actions[-1])
            states.append(obs["state"])
            held.append(env.controller_target()[0])
    finally:
        env.close()
    from sitcom_gym.envs.scene import WORKSPACE_LOW

    assert np.isclose(held[-2][2], WORKSPACE_LOW[2])  # the workspace clip was reached
    np.testing.assert_allclose(controller_targets(states[0], np.stack(actions)), held, atol=1e-6)


def test_history_is_validated(frames):
    from sitcom_gym.world_model.dynamics import observation_history

    _, model = _history_model()
    states, actions = np.zeros((3, 7), np.float32), np.zeros((3, 7), np.float32)
    with pytest.raises(ValueError, match=r"history must have shape \(B, 17\)"):
        model.predict(frames, states, actions, np.zeros((3, 7), np.float32))
    with pytest.raises(ValueError, match="Batch sizes differ.*'history': 2"):
        model.predict(frames, states, actions, np.zeros((2, HISTORY_DIM), np.float32))
    with pytest.raises(ValueError, match="history contains NaN"):
        model.predict(frames, states, actions, np.full((3, HISTORY_DIM), np.nan, np.float32))
    # an observation's previous step
    obs = {"state": np.ones(7), "previous_action": np.full(7, 0.5), "previous_state": np.zeros(7)}
    np.testing.assert_allclose(observation_history(obs).numpy(), np.r_[np.full(7, 0.5), np.ones(7), np.zeros(3)])
    np.testing.assert_array_equal(observation_history({"state": np.ones(7)}).numpy(), np.zeros(HISTORY_DIM))
    # the controller's target, as an offset from the end effector, with or without a previous step
    target = {"controller_target": np.array([1.5, 0.5, 1.0])}
    np.testing.assert_allclose(observation_history({**obs, **target}).numpy()[14:], [0.5, -0.5, 0.0])
    np.testing.assert_allclose(observation_history({"state": np.ones(7), **target}).numpy(),
                               np.r_[np.zeros(14), 0.5, -0.5, 0.0])
    with pytest.raises(ValueError, match=r"'controller_target' must be 3 finite numbers, got \[1.0, 2.0\]"):
        observation_history({**obs, "controller_target": np.array([1.0, 2.0])})
    with pytest.raises(ValueError, match="needs both 'previous_action' and 'previous_state'; it has only "
                                         "'previous_action'"):
        observation_history({"state": np.ones(7), "previous_action": np.zeros(7)})
    with pytest.raises(ValueError, match=r"'previous_state' must be 7 finite numbers, got \[nan"):
        observation_history({**obs, "previous_state": np.full(7, np.nan)})
