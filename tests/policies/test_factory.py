"""make_policy: the one factory behind the SITCOM wrapper's ``policy`` and sitcom-eval's policies."""

import gymnasium as gym
import numpy as np
import pytest

import sitcom_gym  # noqa: F401  (registers the ids)
from sitcom_gym.policies.adapters import CallablePolicy, SB3Policy
from sitcom_gym.policies.factory import POLICY_NAMES, RandomPolicy, make_policy
from sitcom_gym.policies.vla import VLAPolicy

from policy_helpers import repeat_obs


def test_names(carrot_env):
    env = carrot_env
    assert POLICY_NAMES == ("base", "sft", "sft-imagination", "random")
    random = make_policy("random", env, seed=3)
    assert isinstance(random, RandomPolicy)
    np.testing.assert_array_equal(random.act(None), make_policy("random", env, seed=3).act(None))
    assert isinstance(make_policy("sft", env), VLAPolicy)
    with pytest.raises(ValueError, match=r"Unknown policy 'sfft'; use one of \['base', 'sft', 'sft-imagination', 'random'\]"):
        make_policy("sfft", env)
    with pytest.raises(FileNotFoundError, match="No policy checkpoint at missing.pt"):
        make_policy("missing.pt", env)
    with pytest.raises(TypeError, match="A policy must be .* got int"):
        make_policy(42, env)


def test_reuse_loaded_hands_out_one_network_reseeded(carrot_env):
    env = carrot_env
    first = make_policy("sft", env, seed=1, reuse_loaded=True)
    obs, _ = env.reset(seed=90000)
    batch = repeat_obs(obs, 4)
    drawn = first.sample(batch, temperature=1.0)
    again = make_policy("sft", env, seed=1, reuse_loaded=True)
    assert again is first  # reseeded: the same draws again
    np.testing.assert_array_equal(again.sample(batch, temperature=1.0), drawn)
    assert make_policy("sft", env, seed=1) is not first


def test_a_function_proposes_with_seeded_noise_and_none_on_the_widowx_gripper(carrot_env):
    env = carrot_env
    fn = lambda obs: np.array([0.01, 0, 0, 0, 0, 0, 1], np.float32)  # noqa: E731
    obs, _ = env.reset(seed=90000)
    draws = [make_policy(fn, env, seed=5).sample(repeat_obs(obs, 6), temperature=1.0) for _ in range(2)]
    np.testing.assert_array_equal(draws[0], draws[1])
    assert len(np.unique(draws[0][:, :6], axis=0)) == 6 and np.all(draws[0][:, 6] == 1.0)
    policy = make_policy(fn, env, seed=5)
    np.testing.assert_allclose(policy.noise_std, 0.1 * env.action_space.high * np.r_[np.ones(6), 0])
    # the same function through an import: reference gets the same noise
    by_name = make_policy("import:import_targets:constant", env, seed=5)
    assert isinstance(by_name, CallablePolicy) and by_name.name == "import:import_targets:constant"
    np.testing.assert_array_equal(by_name.sample(repeat_obs(obs, 6), temperature=1.0), draws[0])
    # an env that is not a WidowX task has no gripper: every dimension gets noise
    pendulum = gym.make("Pendulum-v1")
    assert make_policy(lambda o: np.zeros(1, np.float32), pendulum).noise_std.tolist() == pytest.approx([0.2])
    pendulum.close()


def test_objects_with_act_and_sb3_models(carrot_env):
    env = carrot_env
    stateful = make_policy("import:import_targets:stateful", env)
    stateful.reset()
    assert isinstance(stateful, CallablePolicy) and stateful.fn.__self__.resets == 1

    class Model:  # the part of an SB3 model the adapter reads
        observation_space = env.observation_space["state"]
        action_space = env.action_space

        def predict(self, obs, deterministic=True):
            return np.zeros((len(obs), 7), np.float32), None

    policy = make_policy(Model(), env)
    obs, _ = env.reset(seed=90000)
    assert isinstance(policy, SB3Policy) and policy.obs_transform(repeat_obs(obs, 2)).shape == (2, 7)
    assert policy.act(obs).shape == (7,)


def test_imagined_rollouts_refuse_a_policy_that_reads_the_simulator(carrot_env):
    env = carrot_env
    with pytest.raises(ValueError, match=r"read env\.unwrapped: a policy that proposes for imagined"):
        make_policy("import:import_targets:reads_the_simulator", env, imagined=True)
    with pytest.raises(ValueError, match="reads the simulator's state .* imagine from the true state"):
        make_policy("import:import_targets:declared_privileged", env, imagined=True)
    from sitcom_gym.envs.expert import ScriptedExpert

    expert = ScriptedExpert(env)
    for proposer in (expert, expert.act):
        with pytest.raises(ValueError, match="reads the simulator's state"):
            make_policy(proposer, env, imagined=True)
    # without imagination the simulator-reading policies are allowed (greedy methods, EnvSim proposers)
    assert make_policy("import:import_targets:reads_the_simulator", env).act(None).shape == (7,)
    assert make_policy("import:import_targets:constant", env, imagined=True).act(None).shape == (7,)
