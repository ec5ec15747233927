"""World-model planning runs with the real env sealed; the oracle's replay is the one declared exception."""

import numpy as np
import pytest
import torch
from reach_policy import ReachPolicy

import sitcom_gym
from sitcom_gym.envs.base import SimulatorSealedError
from sitcom_gym.planning.base import Rollouts
from sitcom_gym.planning.envsim import SimBackend
from sitcom_gym.planning.factory import EnvSimPlanner, WorldModelPlanner
from sitcom_gym.planning.imagined import WorldModelBackend, make_world_model_env
from sitcom_gym.planning.rewards import OracleReward
from sitcom_gym.planning.trajopt import SamplingPlanner


@pytest.fixture(scope="module")
def wm_env(carrot_env):
    from sitcom_gym.world_model import PatchDynamicsModel, PatchTransformerConfig

    torch.manual_seed(0)
    model = PatchDynamicsModel(PatchTransformerConfig(image_size=64, patch_size=16, dim=32, heads=2, encoder_layers=1,
                                                      decoder_layers=1))
    return make_world_model_env(carrot_env, model.eval())


class Watching(ReachPolicy):
    """A reach policy that notes whether the real env was sealed at each call, and may read it."""

    def __init__(self, env, read=None):
        super().__init__()
        self.env, self.read, self.sealed = env, read, []

    def sample(self, obs_batch, temperature=1.0):
        self.sealed.append(self.env.is_sealed)
        if self.read == "model":
            self.env.model  # noqa: B018  (the read is the point)
        elif self.read:
            getattr(self.env, self.read)()
        return super().sample(obs_batch, temperature)


class WatchingOracle(OracleReward):
    """The oracle, noting whether the env was sealed when scoring began."""

    def __init__(self):
        self.sealed = []

    def score(self, rollouts):
        self.sealed.append(rollouts.real_env.is_sealed)
        return super().score(rollouts)


def test_world_model_planning_proposes_imagines_and_scores_sealed_but_replays_unsealed(carrot_env, wm_env):
    obs, _ = carrot_env.reset(seed=0)
    env = carrot_env.unwrapped
    before = env.get_sim_state()
    policy, oracle = Watching(env), WatchingOracle()
    result = WorldModelPlanner(wm_env, reward=oracle).plan(env, obs, policy, 3, num_candidates=3, temperature=1.0)
    assert policy.sealed == [True] * 3 and oracle.sealed == [True]  # proposals, 2 rollout steps, scoring
    assert not env.is_sealed and env.get_sim_state().equals(before)
    env.set_sim_state(before)
    replayed = OracleReward().score(Rollouts(initial_obs=obs, actions=result.actions, real_env=env))
    np.testing.assert_array_equal(result.scores, replayed)  # the sealed plan's oracle is the plain replay


@pytest.mark.parametrize("read", ["get_sim_state", "object_poses", "controller_target", "observation", "model"])
def test_a_policy_reading_the_simulator_during_imagination_raises_naming_the_read(carrot_env, wm_env, read):
    obs, _ = carrot_env.reset(seed=1)
    env = carrot_env.unwrapped
    before = env.get_sim_state()
    with pytest.raises(SimulatorSealedError, match=rf"env\.{read} .* sealed for world-model planning"):
        WorldModelPlanner(wm_env).plan(env, obs, Watching(env, read), 2, num_candidates=2, temperature=1.0)
    assert not env.is_sealed and env.get_sim_state().equals(before)


def test_envsim_is_not_sealed(carrot_env):
    obs, _ = carrot_env.reset(seed=2)
    env = carrot_env.unwrapped
    before = env.get_sim_state()
    policy = Watching(env, "object_poses")  # reads the simulator it plans in: allowed
    EnvSimPlanner(reward=WatchingOracle()).plan(env, obs, policy, 3, num_candidates=2, temperature=1.0)
    assert policy.sealed == [False] * 3 and env.get_sim_state().equals(before)


def test_cem_on_the_world_model_is_sealed_and_a_reward_handed_the_env_must_declare_its_reads(carrot_env, wm_env):
    obs, _ = carrot_env.reset(seed=3)
    env = carrot_env.unwrapped

    class Undeclared:  # asks for the real env, then reads it without the oracle's unsealed block
        needs_real_env = True

        def score(self, rollouts):
            rollouts.real_env.get_sim_state()
            return np.zeros(rollouts.num_candidates)

    oracle = WatchingOracle()
    SamplingPlanner(WorldModelBackend(wm_env), oracle, iterations=1).plan(env, obs, None, 2, num_candidates=3,
                                                                         temperature=1.0)
    assert oracle.sealed == [True]
    with pytest.raises(SimulatorSealedError, match="get_sim_state reads the sim state"):
        SamplingPlanner(WorldModelBackend(wm_env), Undeclared(), iterations=1).plan(env, obs, None, 2,
                                                                                    num_candidates=3, temperature=1.0)
    SamplingPlanner(SimBackend(), Undeclared(), iterations=1).plan(env, obs, None, 2, num_candidates=3,
                                                                   temperature=1.0)  # simulator rollouts: no seal
    assert not env.is_sealed


def test_the_wrappers_greedy_proposal_is_sealed_too(carrot_env, wm_env):
    policy = Watching(carrot_env.unwrapped)
    wrapped = sitcom_gym.SITCOM(carrot_env, policy, planner="world_model", world_model=wm_env, num_candidates=2,
                                horizon=2, greedy_candidate=True)
    wrapped.reset(seed=4)
    policy.sealed.clear()  # (construction probed the policy's actions: not planning)
    wrapped.step(None)
    assert policy.sealed == [True] * 3  # the greedy action, one sample, one rollout step
    assert not carrot_env.unwrapped.is_sealed
