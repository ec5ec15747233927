"""Small envs and a tiny observation-only policy for the planning tests."""

import pytest
from reach_policy import ReachPolicy


@pytest.fixture(scope="session")
def carrot_env():
    import gymnasium as gym

    import sitcom_gym  # noqa: F401  (registers the ids)

    env = gym.make("WidowX-PutCarrotOnPlate-v0", image_size=64)
    yield env
    env.close()


@pytest.fixture
def policy():
    return ReachPolicy()
