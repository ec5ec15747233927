import numpy as np
import pytest

from sitcom_gym.planning.base import PlanResult, Rollouts
from sitcom_gym.planning.factory import EnvSimPlanner
from sitcom_gym.planning.snapshots import snapshots_for
from sitcom_gym.planning.rewards import OracleReward, TaskReward, make_reward


def _first_actions(policy, obs, n):
    from sitcom_gym.planning.base import replicate_observation

    return policy.sample(replicate_observation(obs, n), temperature=1.0)


def test_plan_leaves_real_env_bit_identical(carrot_env, policy):
    obs, _ = carrot_env.reset(seed=1)
    env = carrot_env.unwrapped
    before = env.get_sim_state()
    result = EnvSimPlanner().plan_first_actions(env, obs, _first_actions(policy, obs, 4), policy, horizon=5)
    assert env.get_sim_state().equals(before)
    assert isinstance(result, PlanResult)
    assert result.actions.shape == (4, 5, 7) and result.scores.shape == (4,)
    # the env continues exactly as if no planning had happened
    np.testing.assert_array_equal(env.observation()["image"], obs["image"])


def test_rollout_equals_real_execution(carrot_env, policy):
    obs, _ = carrot_env.reset(seed=2)
    env = carrot_env.unwrapped
    start = env.get_sim_state()
    from sitcom_gym.planning.rewards import RecordingReward

    planner = EnvSimPlanner(reward=RecordingReward("task"))
    result = planner.plan_first_actions(env, obs, _first_actions(policy, obs, 3), policy, horizon=4,
                                        return_rollouts=True)
    assert result.frames.shape == (3, 5, 64, 64, 3)
    assert planner.reward.last.states.shape == (3, 5, 7)
    for i in range(3):
        env.set_sim_state(start)
        frames, states = [obs["image"]], [obs["state"]]
        for a in result.actions[i]:
            o, r, *_ = env.step(a)
            frames.append(o["image"])
            states.append(o["state"])
        np.testing.assert_array_equal(np.stack(frames), result.frames[i])
        np.testing.assert_array_equal(np.stack(states), planner.reward.last.states[i])  # every step's proprio state
        assert r == pytest.approx(result.scores[i], abs=0)  # final task reward = the env's reward
    env.set_sim_state(start)


def test_rollouts_after_first_action_are_greedy_and_batched(carrot_env, policy):
    obs, _ = carrot_env.reset(seed=3)
    env = carrot_env.unwrapped
    start = env.get_sim_state()
    policy.calls = 0
    result = EnvSimPlanner().plan_first_actions(env, obs, _first_actions(policy, obs, 5), policy, horizon=6)
    assert policy.calls == 1 + 5  # one batched policy call per rollout step after the first
    env.set_sim_state(start)
    for a in result.actions[0, :1]:
        o, *_ = env.step(a)
    np.testing.assert_allclose(result.actions[0, 1], policy.act(o), atol=1e-6)
    env.set_sim_state(start)


def test_oracle_reward_matches_task_reward(carrot_env, policy):
    obs, _ = carrot_env.reset(seed=4)
    env = carrot_env.unwrapped
    start = env.get_sim_state()
    first = _first_actions(policy, obs, 3)
    result = EnvSimPlanner(reward="task").plan_first_actions(env, obs, first, policy, horizon=3)
    oracle = OracleReward().score(Rollouts(initial_obs=obs, actions=result.actions, real_env=env))
    np.testing.assert_array_equal(oracle, result.scores)
    assert env.get_sim_state().equals(start)


def test_worker_pool_gives_identical_rollouts(carrot_env, policy):
    obs, _ = carrot_env.reset(seed=5)
    env = carrot_env.unwrapped
    first = _first_actions(policy, obs, 4)
    local = EnvSimPlanner().plan_first_actions(env, obs, first, policy, horizon=3, return_rollouts=True)
    pooled_planner = EnvSimPlanner(workers=2)
    try:
        pooled = pooled_planner.plan_first_actions(env, obs, first, policy, horizon=3, return_rollouts=True)
    finally:
        pooled_planner.close()
    np.testing.assert_array_equal(local.actions, pooled.actions)
    np.testing.assert_array_equal(local.scores, pooled.scores)
    np.testing.assert_array_equal(local.frames, pooled.frames)


def test_plan_proposes_the_candidates_itself(carrot_env, policy):
    obs, _ = carrot_env.reset(seed=6)
    env = carrot_env.unwrapped
    own = np.array([0.01, 0.0, -0.01, 0, 0, 0, 1], np.float32)
    policy.calls = 0
    result = EnvSimPlanner().plan(env, obs, policy, 3, num_candidates=4, temperature=1.0, action=own)
    assert result.actions.shape == (4, 3, 7) and policy.calls == 1 + 2  # 3 samples, then 2 greedy steps
    np.testing.assert_array_equal(result.actions[0, 0], own)
    assert len(np.unique(result.actions[:, 0], axis=0)) == 4
    assert set(result.timings) == {"rollout", "policy", "score"} and "timings" not in result.info


def test_bad_inputs(carrot_env, policy):
    obs, _ = carrot_env.reset(seed=0)
    planner = EnvSimPlanner()
    with pytest.raises(ValueError, match="first_actions"):
        planner.plan_first_actions(carrot_env.unwrapped, obs, np.zeros((2, 6)), policy, 3)
    with pytest.raises(ValueError, match="horizon"):
        planner.plan_first_actions(carrot_env.unwrapped, obs, np.zeros((2, 7)), policy, 0)
    with pytest.raises(ValueError, match="workers"):
        EnvSimPlanner(workers=-1)
    with pytest.raises(ValueError, match="Unknown reward"):
        make_reward("nope")
    with pytest.raises(TypeError, match="score"):
        make_reward(object())
    import gymnasium as gym

    with pytest.raises(TypeError, match="get_sim_state"):  # the oracle replays on simulator snapshots
        OracleReward().score(Rollouts(initial_obs=obs, actions=np.zeros((1, 1, 7)), real_env=gym.make("Pendulum-v1")))
    with pytest.raises(ValueError, match="real env"):
        OracleReward().score(Rollouts(initial_obs=obs, actions=np.zeros((1, 1, 7))))
    with pytest.raises(TypeError, match="Pendulum.* lacks get_sim_state/set_sim_state and is not a Gymnasium Mujoco"):
        snapshots_for(gym.make("Pendulum-v1"))
    with pytest.raises(ValueError, match="imagined"):
        TaskReward().score(Rollouts(initial_obs=obs, actions=np.zeros((1, 1, 7))))
