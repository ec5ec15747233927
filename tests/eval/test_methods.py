"""Method and proposal-policy resolution: no privileged proposer for imagined rollouts."""

import gymnasium as gym
import numpy as np
import pytest

import sitcom_gym  # noqa: F401  (registers the ids)
from sitcom_gym.eval.methods import EpisodeSpec, build_agent, resolve_policy

EXPERT = "import:sitcom_gym.envs.expert:ScriptedExpert"


@pytest.fixture(scope="module")
def env():
    e = gym.make("WidowX-PutCarrotOnPlate-v0", image_size=64)
    yield e
    e.close()


def test_world_model_methods_refuse_a_proposer_that_reads_the_simulator(env):
    with pytest.raises(ValueError, match=r"read env\.unwrapped: world-model methods give proposal policies only"):
        resolve_policy(EXPERT, env, seed=0, imagined=True)
    with pytest.raises(ValueError, match="reads the simulator's state"):
        resolve_policy("import:proposers:declared_privileged", env, seed=0, imagined=True)
    spec = EpisodeSpec("PutCarrotOnPlate", "sitcom-wm", 100000, policy=EXPERT, num_candidates=2, horizon=2,
                       temperature=1.0, execute="plan")
    with pytest.raises(ValueError, match="imagine from the true state"):
        build_agent(spec, env)


def test_observation_only_proposers_still_work_for_world_model_methods(env):
    policy = resolve_policy("import:proposers:observation_only", env, seed=0, imagined=True)
    obs, _ = env.reset(seed=0)
    assert policy.act(obs).shape == (7,)
    # without imagination the expert gets the real env, as a greedy method or an EnvSim proposer
    expert = resolve_policy(EXPERT, env, seed=0)
    assert np.all(np.isfinite(expert.act(obs)))
