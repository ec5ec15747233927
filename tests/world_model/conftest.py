"""Shared fixtures: a tiny dynamics model (fast on the CPU) and synthetic frames."""

import numpy as np
import pytest
import torch


@pytest.fixture()
def tiny_model():
    from sitcom_gym.world_model.dynamics import DynamicsConfig, PatchDynamicsModel

    torch.manual_seed(0)
    model = PatchDynamicsModel(DynamicsConfig(image_size=32, patch_size=8, dim=32, heads=2,
                                              encoder_layers=1, decoder_layers=1))
    for head in (model.patch_head, model.state_head):  # leave the identity init so outputs move
        torch.nn.init.normal_(head.weight, std=0.05)
    return model.eval()


@pytest.fixture()
def frames():
    rng = np.random.default_rng(0)
    return rng.integers(0, 256, (3, 32, 32, 3), dtype=np.uint8)
