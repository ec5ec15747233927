"""The conv_film model: its identity start, conditioning, and each option of the shipped model
(the painted-arm input, the background frame, the history and the proprio MLP), grown onto a
checkpoint that lacks it."""

import copy
import dataclasses

import numpy as np
import pytest
import torch

from sitcom_gym.catalog import HISTORY_DIM
from sitcom_gym.world_model.config import ConvFiLMConfig, PatchTransformerConfig
from sitcom_gym.world_model.conv import ConvDynamicsModel
from sitcom_gym.world_model.dynamics import DynamicsModel, unroll

ARM_STATES = np.array([[0.25, 0.0, 0.16, 0, 0, 0, 1.0], [0.35, 0.1, 0.05, 0, 0, 0.4, 0.2],
                       [0.2, -0.1, 0.1, 0, 0, 0, 0.6]], np.float32)


def test_conv_model_starts_as_the_identity(conv_config, frames):
    model = ConvDynamicsModel(conv_config)
    img, st = model.predict(frames, np.ones((3, 7), np.float32), np.zeros((3, 7), np.float32))
    np.testing.assert_array_equal(img, frames)
    np.testing.assert_allclose(st, 1.0)


def test_conv_model_is_batched_deterministic_and_action_conditioned(conv_model, frames):
    states = np.zeros((3, 7), np.float32)
    img, st = conv_model.predict(frames, states, np.full((3, 7), 0.02, np.float32))
    one_img, one_st = conv_model.predict(frames[1], states[1], np.full(7, 0.02, np.float32))
    np.testing.assert_array_equal(one_img, img[1])
    np.testing.assert_allclose(one_st, st[1], atol=1e-5)
    other_img, other_st = conv_model.predict(frames, states, np.full((3, 7), -0.05, np.float32))
    assert not np.array_equal(img, other_img) and not np.allclose(st, other_st)


@pytest.mark.parametrize("fields, message", [
    (dict(image_size=24, patch_size=8), "must be even"),
    (dict(channels=12), "channels must be a multiple of 8"),
    (dict(middle_blocks=-1), "must be >= 0"),
    (dict(arm_input="mars"), "arm_input.*'mars'"),
    (dict(proprio_hidden=8), "proprio_hidden must be 0, or > 0 for a model with history"),
])
def test_config_validation(fields, message):
    with pytest.raises(ValueError, match=message):
        ConvDynamicsModel(ConvFiLMConfig(**fields))


def test_the_conv_model_takes_only_its_own_config():
    with pytest.raises(TypeError, match="needs a ConvFiLMConfig, got PatchTransformerConfig"):
        ConvDynamicsModel(PatchTransformerConfig())


# ---------------------------------------------------------------------- reading the painted arm
def test_arm_input_blends_the_painted_arm_by_a_learned_gate(conv_model, frames):
    from sitcom_gym.envs.arm_painter import ArmPainter

    state = conv_model.checkpoint_state()
    assert DynamicsModel.from_checkpoint(state).arm_merge is None
    reading = DynamicsModel.from_checkpoint(state, arm_input="sim")
    assert reading.config.arm_input == "sim" and reading.arm_gate is not None
    actions = np.full((3, 7), 0.01, np.float32)
    img, next_state = reading.predict(frames, ARM_STATES, actions)
    plain_img, plain_state = conv_model.predict(frames, ARM_STATES, actions)
    np.testing.assert_array_equal(next_state, plain_state)  # the state head does not read the arm
    rgb, mask = ArmPainter("sim", 32).paint(next_state)
    assert mask.any() and (~mask).any()
    # at the start: the checkpoint's frame off the arm, half of it and half the painted arm on it
    np.testing.assert_array_equal(img[~mask], plain_img[~mask])
    mean = (plain_img[mask].astype(float) + rgb[mask]) / 2
    assert np.abs(img[mask] - mean).max() <= 1.0
    # the frame loss reaches the input and the gate
    out, _ = reading.train()(reading.frames_to_tensor(frames), torch.from_numpy(ARM_STATES), torch.from_numpy(actions))
    out.mean().backward()
    assert reading.arm_merge.weight.grad.abs().sum() > 0 and reading.arm_gate.weight.grad.abs().sum() > 0
    # a shut gate leaves the network's own frame, an open one shows the painted arm
    reading.eval()
    with torch.no_grad():
        reading.arm_gate.bias.fill_(-30.0)
    np.testing.assert_array_equal(reading.predict(frames, ARM_STATES, actions)[0], plain_img)
    with torch.no_grad():
        reading.arm_gate.bias.fill_(30.0)
    img = reading.predict(frames, ARM_STATES, actions)[0]
    np.testing.assert_array_equal(img[mask], rgb[mask])
    # the painter holds a GL context: a copy builds its own and paints the same
    np.testing.assert_array_equal(copy.deepcopy(reading).predict(frames, ARM_STATES, actions)[0], img)
    # an arm_input checkpoint reloads with its weights, with or without the same domain asked for
    for override in ("sim", None):
        again = DynamicsModel.from_checkpoint(reading.checkpoint_state(), arm_input=override)
        assert again.config.arm_input == "sim"
        torch.testing.assert_close(again.arm_gate.bias, reading.arm_gate.bias)
        torch.testing.assert_close(again.arm_merge.weight, reading.arm_merge.weight)
    with pytest.raises(ValueError, match="reads the arm of the 'sim' domain; arm_input 'bridge' cannot replace it"):
        DynamicsModel.from_checkpoint(reading.checkpoint_state(), arm_input="bridge")


# ---------------------------------------------------------------------- the background frame
def test_background_is_recalled_through_a_learned_gate(conv_model, frames):
    state = conv_model.checkpoint_state()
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
    plain_img, plain_state = conv_model.predict(*args)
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


def test_the_painted_arm_is_blended_over_the_recalled_background(conv_model, frames):
    from sitcom_gym.envs.arm_painter import ArmPainter

    model = DynamicsModel.from_checkpoint(conv_model.checkpoint_state(), arm_input="sim", add_background=True)
    model.set_background(frames[2:])
    with torch.no_grad():  # both gates wide open: the arm where it is painted, the background elsewhere
        model.arm_gate.bias.fill_(30.0)
        model.background_gate.bias.fill_(30.0)
    img, next_state = model.predict(frames, ARM_STATES, np.full((3, 7), 0.01, np.float32))
    rgb, mask = ArmPainter("sim", 32).paint(next_state)
    assert mask.any() and (~mask).any()
    np.testing.assert_array_equal(img[mask], rgb[mask])
    np.testing.assert_array_equal(img[~mask], np.repeat(frames[2:], 3, axis=0)[~mask])


def test_background_is_validated(conv_model, conv_config, frames):
    with pytest.raises(ValueError, match="has no background"):
        conv_model.set_background(frames)
    recalling = ConvDynamicsModel(dataclasses.replace(conv_config, background=True))
    with pytest.raises(ValueError, match=r"shape \(B, 32, 32, 3\)"):
        recalling.set_background(np.zeros((2, 16, 16, 3), np.uint8))
    with pytest.raises(ValueError, match="at least one frame"):
        recalling.set_background(np.zeros((0, 32, 32, 3), np.uint8))


# ---------------------------------------------------------------------- the previous step (history)
def test_add_history_keeps_a_checkpoints_predictions_until_it_learns(conv_model, frames):
    state = conv_model.checkpoint_state()
    assert not DynamicsModel.from_checkpoint(state).reads_history
    reading = DynamicsModel.from_checkpoint(state, add_history=True)
    assert reading.reads_history and not conv_model.reads_history
    states, actions = np.zeros((3, 7), np.float32), np.full((3, 7), 0.01, np.float32)
    history = np.random.default_rng(0).normal(0, 0.03, (3, HISTORY_DIM)).astype(np.float32)
    plain = conv_model.predict(frames, states, actions)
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
    np.testing.assert_array_equal(conv_model.predict(frames, states, actions, history)[1], plain[1])
    # the history input travels with the checkpoint
    again = DynamicsModel.from_checkpoint(reading.checkpoint_state())
    np.testing.assert_array_equal(again.predict(frames, states, actions, history)[1], moved)


def _reading_history(conv_model):
    """``conv_model`` grown the history input, moved away from its zero start."""
    reading = DynamicsModel.from_checkpoint(conv_model.checkpoint_state(), add_history=True)
    with torch.no_grad():
        torch.nn.init.normal_(reading.history_in.weight, std=0.5)
    return reading


def test_unroll_hands_each_step_the_previous_action_and_predicted_state_change(conv_model, frames):
    from sitcom_gym.world_model.history import advance_target, previous_step

    model = _reading_history(conv_model)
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


def test_the_proprio_mlp_predicts_the_pose_and_the_frame_the_opening(conv_model, frames):
    reading = _reading_history(conv_model)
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
    with pytest.raises(ValueError, match="proprio_hidden must be 0, or > 0 for a model with history"):
        DynamicsModel.from_checkpoint(conv_model.checkpoint_state(), add_proprio=16)
