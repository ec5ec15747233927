"""Test-wide setup: find the local Menagerie copy, keep progress bars and torchrl quiet; shared fixtures."""

import os
from pathlib import Path

import pytest

_shared = Path(__file__).resolve().parents[2] / "shared" / "menagerie"
if "MENAGERIE_ROOT" not in os.environ and (_shared / "trossen_wx250s").is_dir():
    os.environ["MENAGERIE_ROOT"] = str(_shared)
os.environ.setdefault("SITCOM_NO_PROGRESS", "1")
os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")


@pytest.fixture(scope="session")
def tiny_world_model(tmp_path_factory):
    """``make(image_size) -> path`` of a seeded, untrained one-block conv world model for that frame size."""
    import torch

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


@pytest.fixture(scope="module")
def carrot_env():
    """The plain WidowX carrot task at 64 px, shared by a module's tests (the size the shipped VLAs read)."""
    import gymnasium as gym

    env = gym.make("WidowX-PutCarrotOnPlate-v0", image_size=64)
    yield env
    env.close()


@pytest.fixture(autouse=True)
def _restore_torch_threads():
    """Scripts and trainers set torch's thread count (``--threads``); the next test gets the count back."""
    import torch

    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)
