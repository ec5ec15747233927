"""Shared by the experiment tests: short real expert episodes, a tiny world model, torch's thread count kept."""

import pytest
import torch


@pytest.fixture(scope="session")
def expert_episodes(tmp_path_factory):
    """One short scripted-expert episode per task at 32 px: real scenes, so the simulator can replay their
    object positions."""
    from gymnasium.wrappers import TimeLimit

    from sitcom_gym.catalog import TASK_MODULES
    from sitcom_gym.data.episodes import episode_path, write_episode
    from sitcom_gym.data.record import record_episode
    from sitcom_gym.envs import WidowXEnv
    from sitcom_gym.envs.expert import ScriptedExpert

    folder = tmp_path_factory.mktemp("expert_episodes")
    for i, task in enumerate(TASK_MODULES):
        env = WidowXEnv(task, domain="sim", image_size=32)
        expert = ScriptedExpert(env, noise=0.05, seed=i)
        episode = record_episode(TimeLimit(env, 16), expert.act, seed=i, meta={"task": task, "domain": "sim"})
        write_episode(episode_path(folder, i), episode)
        env.close()
    return folder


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
