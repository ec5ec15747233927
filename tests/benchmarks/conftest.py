"""Shared by the benchmark tests: tiny world-model checkpoints, and torch's thread count kept as it was."""

import pytest
import torch


@pytest.fixture(scope="session")
def tiny_world_model(tmp_path_factory):
    """``make(image_size) -> path`` of a seeded, untrained one-block conv world model for that frame size."""
    from sitcom_gym.checkpoint_io import save_checkpoint
    from sitcom_gym.world_model import ConvDynamicsModel, ConvFiLMConfig

    def make(image_size: int):
        path = tmp_path_factory.mktemp("world_model") / f"conv_{image_size}px.pt"
        torch.manual_seed(0)
        model = ConvDynamicsModel(ConvFiLMConfig(image_size=image_size, patch_size=8, channels=8,
                                                 encoder_blocks=1, middle_blocks=1, decoder_blocks=1, cond_dim=8))
        save_checkpoint(path, model.checkpoint_state())
        return path

    return make


@pytest.fixture(autouse=True)
def _restore_torch_threads():
    """The scripts set torch's thread count (``--threads``); the next test gets the count back."""
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)
