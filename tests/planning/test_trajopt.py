"""CEM/MPPI over either rollout backend: same interface as Algorithm 1, policy-free."""

import gymnasium as gym
import numpy as np
import pytest

import sitcom_gym
from sitcom_gym.planning.envsim import SimBackend
from sitcom_gym.planning.rewards import EnvReward
from sitcom_gym.planning.trajopt import SamplingPlanner


class _Recording:
    """A reward that remembers the scores it gave (one array per iteration)."""

    def __init__(self, inner):
        self.inner, self.given = inner, []

    def score(self, rollouts):
        scores = self.inner.score(rollouts)
        self.given.append(np.asarray(scores))
        return scores


@pytest.mark.parametrize("method", ["cem", "mppi"])
def test_sampling_planners_on_simulator_snapshots(method):
    env = gym.make("Reacher-v5")
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    reward = _Recording(EnvReward())
    planner = SamplingPlanner(SimBackend(), reward, method=method, iterations=3, elites=2, seed=1)
    before = base.data.qpos.copy(), base.data.qvel.copy(), base.np_random.bit_generator.state
    result = planner.plan(base, obs, None, 4, num_candidates=6, temperature=1.0)
    after = base.data.qpos, base.data.qvel, base.np_random.bit_generator.state
    assert all(np.array_equal(a, b) for a, b in zip(before[:2], after[:2])) and before[2] == after[2]
    low, high = env.action_space.low, env.action_space.high
    assert result.actions.shape == (6, 4, 2) and np.all(result.actions >= low) and np.all(result.actions <= high)
    assert len(reward.given) == 3
    np.testing.assert_array_equal(result.scores, reward.given[-1])
    if method == "cem":  # the elites stay in the population: the best sequence found is never lost
        best = [g.max() for g in reward.given]
        assert best == sorted(best)
    # a rolled-out sequence's score is what the env gives for it
    planner.seed(1)
    again = planner.plan(base, obs, None, 4, num_candidates=6, temperature=1.0)
    np.testing.assert_array_equal(again.actions, result.actions)
    i = result.best_index
    total = sum(base.step(a)[1] for a in result.actions[i])
    assert total == pytest.approx(result.scores[i], rel=1e-12)
    env.close()


def test_cem_on_the_widowx_task_reward_through_the_wrapper():
    env = gym.make("WidowX-PutCarrotOnPlate-v0", image_size=32)
    wrapped = sitcom_gym.SITCOM(env, lambda o: np.zeros(7, np.float32), planner="envsim", algorithm="cem",
                                num_candidates=3, horizon=2)
    assert isinstance(wrapped.planner, SamplingPlanner) and wrapped.planner.reward.__class__.__name__ == "TaskReward"
    wrapped.planner.iterations = 2
    wrapped.reset(seed=0)
    start = env.unwrapped.get_sim_state()
    own = np.array([0.01, 0, 0, 0, 0, 0, 1], np.float32)
    result = wrapped.planner.plan(env.unwrapped, wrapped._obs, wrapped.policy, 2, num_candidates=3, temperature=1.0,
                                  action=own)
    assert env.unwrapped.get_sim_state().equals(start)
    assert result.info["method"] == "cem" and result.actions.shape == (3, 2, 7)
    _, _, _, _, info = wrapped.step(own)
    assert info["sitcom"]["executed_actions"].shape == (2, 7)
    with pytest.raises(ValueError, match="planner='cem' is no longer a shorthand"):
        sitcom_gym.SITCOM(env, lambda o: np.zeros(7, np.float32), planner="cem", algorithm="mppi")
    with pytest.raises(ValueError, match="algorithm must be one of"):
        sitcom_gym.SITCOM(env, lambda o: np.zeros(7, np.float32), algorithm="random-shooting")
    env.close()


def test_bad_settings():
    with pytest.raises(ValueError, match="method"):
        SamplingPlanner(SimBackend(), "env", method="ilqr")
    with pytest.raises(ValueError, match="iterations"):
        SamplingPlanner(SimBackend(), "env", iterations=0)
    with pytest.raises(ValueError, match="init_std"):
        SamplingPlanner(SimBackend(), "env", init_std=0.0)


class _ReadsObservations:
    """The task reward, declared as reading observations (so the backend must render)."""

    reads_observations = True

    def __init__(self):
        from sitcom_gym.planning.rewards import TaskReward

        self.inner = TaskReward()

    def score(self, rollouts):
        assert rollouts.final_obs is not None and rollouts.final_obs["image"].shape[0] == 6
        return self.inner.score(rollouts)


@pytest.mark.parametrize("workers", [0, 2])
def test_open_loop_sequences_on_the_task_reward_render_nothing_and_score_the_same(workers, monkeypatch):
    from sitcom_gym.planning.rewards import TaskReward

    from sim_probe import probe_simulator

    env = gym.make("WidowX-PutCarrotOnPlate-v0", image_size=32)
    obs, _ = env.reset(seed=3)
    base = env.unwrapped
    backend = SimBackend(workers)
    results = {}
    try:
        for name, reward in (("observed", _ReadsObservations()), ("unobserved", TaskReward())):
            counts = probe_simulator(env, monkeypatch)
            planner = SamplingPlanner(backend, reward, method="cem", iterations=2, elites=2, seed=5)
            results[name] = planner.plan(base, obs, None, 3, num_candidates=6, temperature=1.0)
            results[name + "_renders"] = counts["_render"]
            monkeypatch.undo()
    finally:
        backend.close()
    assert results["unobserved_renders"] == 0
    if workers == 0:  # in-process, every observed step renders: 2 iterations x 6 candidates x 3 steps
        assert results["observed_renders"] == 2 * 6 * 3
    np.testing.assert_array_equal(results["observed"].actions, results["unobserved"].actions)
    np.testing.assert_array_equal(results["observed"].scores, results["unobserved"].scores)
    env.close()
