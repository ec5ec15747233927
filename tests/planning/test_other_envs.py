"""SITCOM around envs other than the WidowX tasks: Gymnasium MuJoCo envs and dm_control tasks."""

import gymnasium as gym
import numpy as np
import pytest

import sitcom_gym
from sitcom_gym.planning.factory import EnvSimPlanner
from sitcom_gym.planning.rewards import EnvReward
from sitcom_gym.planning.snapshots import snapshots_for


class LinearPolicy:
    """``tanh(W obs)`` in the bounds; samples add seeded noise (a Policy for array observations)."""

    def __init__(self, env, seed=0):
        space = env.action_space
        self.low, self.high = space.low, space.high
        self.w = np.random.default_rng(seed).normal(0, 0.5, (space.shape[0], env.observation_space.shape[0]))
        self.rng = np.random.default_rng(seed)

    def act(self, obs):
        return self.sample(np.asarray(obs)[None], 0.0)[0]

    def sample(self, obs_batch, temperature=1.0):
        out = np.tanh(np.asarray(obs_batch) @ self.w.T) * self.high
        out = out + self.rng.normal(0, 0.3 * temperature, out.shape) * self.high
        return np.clip(out, self.low, self.high).astype(np.float32)

    def reset(self):
        pass


@pytest.mark.parametrize("env_id", ["Reacher-v5", "DMC-reacher-easy-v0"])
def test_sitcom_with_the_env_reward_replays_exactly(env_id):
    env = gym.make(env_id)
    wrapped = sitcom_gym.SITCOM(env, LinearPolicy(env), num_candidates=4, horizon=5, execute=2)
    assert isinstance(wrapped.planner.reward, EnvReward)  # the default where there are no task reward terms
    obs, _ = wrapped.reset(seed=1)
    base = env.unwrapped
    snapshots = snapshots_for(base)
    start = snapshots.get(base)
    result = wrapped.planner.plan(base, obs, wrapped.policy, 5, num_candidates=4, temperature=1.0)
    assert snapshots.get(base).equals(start)
    for i in range(4):  # each score is the sum of the env's rewards along that candidate
        snapshots.set(base, start)
        total = sum(base.step(a)[1] for a in result.actions[i])
        assert total == pytest.approx(result.scores[i], rel=1e-12)
    snapshots.set(base, start)
    _, reward, _, _, info = wrapped.step(None)
    out = info["sitcom"]
    assert out["executed_actions"].shape == (2, env.action_space.shape[0])
    np.testing.assert_array_equal(out["executed_actions"], out["candidate_actions"][out["chosen_index"], :2])
    env.close()


def test_termination_inside_a_rollout_ends_that_candidate():
    env = gym.make("InvertedPendulum-v5")  # terminates once the pole tilts past 0.2 rad
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    push = np.array([[3.0], [0.0], [-3.0]], np.float32)  # pushed hard both ways, or left alone
    planner = EnvSimPlanner(reward=EnvReward())
    result = planner.plan_first_actions(base, obs, push, _Repeat(push), 12)
    terminated = result.info["terminated"]
    assert terminated[0] and terminated[2] and not terminated[1]
    for i in (0, 2):
        steps_alive = int(result.scores[i]) + 1  # reward 1 per upright step, 0 for the one that ends it
        assert 0 < steps_alive < 12
        np.testing.assert_array_equal(result.actions[i, steps_alive:], 0.0)  # nothing recorded after the end
        np.testing.assert_array_equal(result.actions[i, :steps_alive], push[[i] * steps_alive])
    assert result.scores[1] == 12
    env.close()


class _Repeat:
    """Repeats each candidate's first action (greedy = the same push again)."""

    def __init__(self, actions):
        self.actions = actions

    def sample(self, obs_batch, temperature=1.0):
        return self.actions.copy()

    def act(self, obs):
        return self.actions[0]

    def reset(self):
        pass


def test_discounted_env_reward():
    from sitcom_gym.planning.base import Rollouts

    rollouts = Rollouts(initial_obs=None, actions=np.zeros((2, 3, 1)), rewards=np.array([[1.0, 1.0, 1.0], [0, 0, 2]]))
    np.testing.assert_allclose(EnvReward(0.5).score(rollouts), [1.75, 0.5])
    np.testing.assert_allclose(EnvReward().score(rollouts), [3.0, 2.0])
    with pytest.raises(ValueError, match="discount"):
        EnvReward(0.0)
    with pytest.raises(ValueError, match="per-step rewards"):
        EnvReward().score(Rollouts(initial_obs=None, actions=np.zeros((1, 1, 1))))


def test_worker_pool_on_a_gymnasium_env_gives_identical_plans():
    env = gym.make("Reacher-v5")
    obs, _ = env.reset(seed=2)
    policy = LinearPolicy(env)
    first = policy.sample(np.repeat(obs[None], 4, 0), 1.0)
    local = EnvSimPlanner(reward="env").plan_first_actions(env.unwrapped, obs, first, policy, 4)
    pooled_planner = EnvSimPlanner(reward="env", workers=2)
    try:
        pooled = pooled_planner.plan_first_actions(env.unwrapped, obs, first, policy, 4)
    finally:
        pooled_planner.close()
    np.testing.assert_array_equal(local.actions, pooled.actions)
    np.testing.assert_array_equal(local.scores, pooled.scores)


def test_workers_refuse_an_env_they_cannot_rebuild():
    env = gym.make("DMC-cartpole-swingup-v0")
    with pytest.raises(ValueError, match="workers > 0 needs an env that a worker process can rebuild"):
        sitcom_gym.SITCOM(env, LinearPolicy(env), workers=2)

