"""The patch transformer: its identity start, the compositing mask, size and config checks."""

import numpy as np
import pytest
import torch

from sitcom_gym.world_model.config import ConvFiLMConfig, PatchTransformerConfig
from sitcom_gym.world_model.patch import PatchDynamicsModel

TINY = dict(image_size=32, patch_size=8, dim=32, heads=2, encoder_layers=1, decoder_layers=1)


def test_identity_init_predicts_input_frame(frames):
    model = PatchDynamicsModel(PatchTransformerConfig(**TINY))
    img, st = model.predict(frames, np.ones((3, 7), np.float32), np.zeros((3, 7), np.float32))
    np.testing.assert_array_equal(img, frames)
    np.testing.assert_allclose(st, 1.0)


def test_composite_mask_gates_the_residual(tiny_model, frames):
    """A closed mask leaves every pixel as it was, whatever the residual head predicts."""
    state, action = np.zeros((3, 7), np.float32), np.ones((3, 7), np.float32)
    moved = tiny_model.predict(frames, state, action)[0]
    assert np.abs(moved.astype(int) - frames).max() > 0  # the fixture's residual head is not zero
    with torch.no_grad():
        tiny_model.mask_head.bias.fill_(-50.0)
        tiny_model.mask_head.weight.zero_()
    np.testing.assert_array_equal(tiny_model.predict(frames, state, action)[0], frames)


def test_the_patch_transformer_ignores_history(tiny_model, frames):
    assert not tiny_model.reads_history
    args = (frames, np.zeros((3, 7)), np.full((3, 7), 0.01))
    np.testing.assert_array_equal(tiny_model.predict(*args)[0], tiny_model.predict(*args, np.ones((3, 17)))[0])


def test_parameter_count_is_a_few_million_at_most():
    assert 1e5 < PatchDynamicsModel(PatchTransformerConfig()).num_parameters() < 3e6


@pytest.mark.parametrize("fields, message", [
    (dict(image_size=30), "multiple of patch_size"),
    (dict(dim=30, heads=4), "divisible by heads"),
    (dict(encoder_layers=0), "encoder_layers, decoder_layers and mlp_ratio must be >= 1"),
])
def test_config_validation(fields, message):
    with pytest.raises(ValueError, match=message):
        PatchDynamicsModel(PatchTransformerConfig(**fields))


def test_the_patch_transformer_takes_only_its_own_config():
    with pytest.raises(TypeError, match="needs a PatchTransformerConfig, got ConvFiLMConfig"):
        PatchDynamicsModel(ConvFiLMConfig())
