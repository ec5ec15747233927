"""Planning never disturbs the real env: a sample of the randomized trials of benchmarks/no_disturbance.py.

Also checks that the trial harness is sensitive: planners that leak (step the real env,
restore only part of its state, or draw from its RNG) are caught.
"""

import numpy as np
import pytest

from reliability_helpers import load_benchmark, single_torch_thread

bench = load_benchmark("no_disturbance")


@pytest.fixture(scope="module")
def planners():
    p = bench.Planners()
    with single_torch_thread():
        yield p
    p.close()


def _trials(kinds, count, seed):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        t = bench.draw_trial(rng)
        if t["planner"] in kinds:
            out.append(t)
    return out


@pytest.mark.parametrize("trial", _trials({"envsim", "world_model", "cem", "mppi"}, 6, seed=123),
                         ids=lambda t: f"{t['planner']}-n{t['n']}-l{t['horizon']}-{t['execute']}")
def test_random_trial_leaves_real_env_untouched_and_replays_exactly(trial, planners):
    assert bench.run_trial(trial, planners) == []


def test_trial_with_worker_processes(planners):
    trial = dict(_trials({"envsim"}, 1, seed=5)[0], planner="envsim_workers", n=3, horizon=2, sitcom_steps=1)
    assert bench.run_trial(trial, planners) == []


class _Leaky:
    """EnvSim that forgets to restore one part of the real env's state."""

    def __init__(self, leak):
        from sitcom_gym.planning.envsim import EnvSimPlanner

        self.inner, self.leak = EnvSimPlanner(), leak

    def plan(self, real_env, obs, first_actions, policy, horizon, return_rollouts=False):
        env = real_env.unwrapped
        result = self.inner.plan(real_env, obs, first_actions, policy, horizon)
        if self.leak == "step":
            env.step(first_actions[0])
        elif self.leak == "qvel":  # a restore of qpos only would leave velocities like this
            env.data.qvel[:] += 1e-12
        elif self.leak == "rng":
            env.np_random.random()
        elif self.leak == "counter":
            env._episode = dict(env._episode, grasp_streak=env._episode["grasp_streak"] + 1)
        return result


@pytest.mark.parametrize("leak", ["step", "qvel", "rng", "counter"])
def test_harness_catches_a_leaky_planner(leak, monkeypatch):
    planners = bench.Planners()
    monkeypatch.setattr(planners, "get", lambda kind, env: _Leaky(leak))
    trial = dict(_trials({"envsim"}, 1, seed=7)[0], n=2, horizon=2, sitcom_steps=1, warmup_steps=2)
    problems = bench.run_trial(trial, planners)
    assert any("plan call" in p for p in problems), problems
