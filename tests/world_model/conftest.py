"""Shared fixtures: a tiny dynamics model (fast on the CPU) and synthetic frames."""

import numpy as np
import pytest
import torch


@pytest.fixture()
def tiny_model():
    from sitcom_gym.world_model.config import PatchTransformerConfig
    from sitcom_gym.world_model.patch import PatchDynamicsModel

    torch.manual_seed(0)
    model = PatchDynamicsModel(PatchTransformerConfig(image_size=32, patch_size=8, dim=32, heads=2,
                                                      encoder_layers=1, decoder_layers=1))
    for head in (model.patch_head, model.state_head):  # leave the identity init so outputs move
        torch.nn.init.normal_(head.weight, std=0.05)
    return model.eval()


@pytest.fixture()
def frames():
    rng = np.random.default_rng(0)
    return rng.integers(0, 256, (3, 32, 32, 3), dtype=np.uint8)


@pytest.fixture()
def conv_config():
    """A tiny conv_film architecture (32 px frames)."""
    from sitcom_gym.world_model.config import ConvFiLMConfig

    return ConvFiLMConfig(image_size=32, patch_size=4, channels=8, encoder_blocks=1, middle_blocks=1,
                          decoder_blocks=1, cond_dim=16)


@pytest.fixture()
def conv_model(conv_config):
    """A tiny conv_film model moved away from its identity start (its FiLM layers condition)."""
    from sitcom_gym.world_model.conv import ConvDynamicsModel

    torch.manual_seed(0)
    model = ConvDynamicsModel(conv_config)
    torch.nn.init.normal_(model.head.weight, std=0.05)
    torch.nn.init.normal_(model.state_head[-1].weight, std=0.05)
    for block in [*model.encoder, *model.middle, *model.decoder]:  # FiLM starts at zero: no conditioning
        torch.nn.init.normal_(block.film.weight, std=0.5)
    return model.eval()
