"""Shared by the experiment tests: short real expert episodes (the tiny world model is in tests/conftest.py)."""

import pytest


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
