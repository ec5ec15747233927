"""Planning never disturbs the real env: a sample of the randomized trials of benchmarks/no_disturbance.py.

Also checks that the trial harness is sensitive, for every kind of simulator snapshot: planners
that leak (step the real env, restore only part of its state, or draw from its RNG) are caught.
"""

import numpy as np
import pytest

from benchmarks import no_disturbance as bench
from reliability_helpers import single_torch_thread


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


def _one_trial_per_kind(seed):
    rng, trials = np.random.default_rng(seed), {}
    while len(trials) < len(bench.PLANNERS) - 2:  # the worker-pool kinds have their own test
        t = bench.draw_trial(rng)
        if "workers" not in t["planner"]:
            trials.setdefault(t["planner"], t)
    return [trials[k] for k in sorted(trials)]


@pytest.mark.parametrize("trial", _one_trial_per_kind(seed=123),
                         ids=lambda t: f"{t['planner']}-{t['env_id']}-n{t['n']}-l{t['horizon']}-{t['execute']}")
def test_random_trial_leaves_real_env_untouched_and_replays_exactly(trial, planners):
    assert bench.run_trial(trial, planners) == []


@pytest.mark.parametrize("family", ["widowx", "gym"])
def test_trial_with_worker_processes(family, planners):
    kind = {"widowx": "envsim", "gym": "gym_envsim"}[family]
    trial = dict(_trials({kind}, 1, seed=5)[0], planner=f"{kind}_workers", n=3, horizon=2, sitcom_steps=1)
    assert bench.run_trial(trial, planners) == []


class _Leaky:
    """EnvSim that forgets to restore one part of the real env's state."""

    def __init__(self, leak, reward="task"):
        from sitcom_gym.planning.factory import EnvSimPlanner

        self.inner, self.leak = EnvSimPlanner(reward=reward), leak

    def plan(self, real_env, obs, policy, horizon, **kwargs):
        env = real_env.unwrapped
        result = self.inner.plan(real_env, obs, policy, horizon, **kwargs)
        data = env.physics.data if hasattr(env, "physics") else env.data
        if self.leak == "step":
            env.step(result.actions[0, 0])
        elif self.leak == "qvel":  # a restore of qpos only would leave velocities like this
            data.qvel[:] += 1e-12
        elif self.leak == "rng":
            env.np_random.random()
        elif self.leak == "counter":
            env._episode = dict(env._episode, grasp_streak=env._episode["grasp_streak"] + 1)
        elif self.leak == "attribute":  # Reacher-v5 keeps its goal in an attribute too
            env.goal = env.goal + 1e-12
        elif self.leak == "derived":  # a body position the env may read before its next step
            data.xpos[1] += 1e-12
        elif self.leak == "step_count":
            env.dm_env._step_count += 1
        elif self.leak == "task_rng":
            env.dm_env.task.random.rand()
        return result


@pytest.mark.parametrize("kind, leak", [("envsim", "step"), ("envsim", "qvel"), ("envsim", "rng"),
                                        ("envsim", "counter"), ("gym_envsim", "step"), ("gym_envsim", "qvel"),
                                        ("gym_envsim", "rng"), ("gym_envsim", "attribute"),
                                        ("gym_envsim", "derived"), ("dmc_envsim", "qvel"),
                                        ("dmc_envsim", "step_count"), ("dmc_envsim", "task_rng")])
def test_harness_catches_a_leaky_planner(kind, leak, monkeypatch):
    planners = bench.Planners()
    monkeypatch.setattr(planners, "get", lambda _, env: _Leaky(leak, "task" if kind == "envsim" else "env"))
    trial = dict(_trials({kind}, 1, seed=7)[0], n=2, horizon=2, sitcom_steps=1, warmup_steps=2)
    if leak == "attribute":
        trial["env_id"] = "Reacher-v5"
    problems = bench.run_trial(trial, planners)
    assert any("plan call" in p for p in problems), problems


class _FailingPolicy(bench.NoisyReach):
    """Raises on its ``fail_at``-th batch: a policy crashing in the middle of the rollouts."""

    def __init__(self, fail_at):
        super().__init__([0.3, 0.0, 0.05], seed=0)
        self.calls, self.fail_at = 0, fail_at

    def sample(self, obs_batch, temperature=1.0):
        self.calls += 1
        if self.calls == self.fail_at:
            raise RuntimeError("policy crashed mid-rollout")
        return super().sample(obs_batch, temperature)


@pytest.mark.parametrize("planner", ["envsim", "world_model"])
def test_a_crash_during_planning_leaves_the_real_env_untouched(planner, planners):
    import gymnasium as gym

    import sitcom_gym

    env = gym.make("WidowX-PutCarrotOnPlate-v0", image_size=32)
    policy = _FailingPolicy(fail_at=3)  # 1: the first actions, 2-3: greedy rollout steps
    wrapped = sitcom_gym.SITCOM(env, policy, planner=planners.get(planner, env), num_candidates=3, horizon=4)
    wrapped.reset(seed=2)
    for _ in range(3):
        env.step(policy.act(wrapped._obs))
    wrapped._obs = env.unwrapped.observation()
    before = env.unwrapped.get_sim_state()
    with pytest.raises(RuntimeError, match="mid-rollout"):
        wrapped.step()
    assert env.unwrapped.get_sim_state().equals(before)
    env.close()


@pytest.mark.parametrize("kind", sorted(k for k, (family, _) in bench.PLANNERS.items()
                                        if family == "widowx" and "workers" not in k))
def test_planning_is_sealed_exactly_where_it_imagines(kind, planners, monkeypatch):
    """World-model steps run with the real env sealed; simulator steps (EnvSim's rollouts, the oracle's
    replay) run unsealed; either way the real env ends as it was."""
    import gymnasium as gym

    from sitcom_gym.planning.envsim import SimBackend
    from sitcom_gym.planning.imagined import WorldModelBackend

    env = gym.make(bench.TASK_IDS[0], image_size=bench.IMAGE_SIZE)
    planner = planners.get(kind, env)
    obs, _ = env.reset(seed=3)
    env.step(np.zeros(7, np.float32))  # a last step for the robot to report
    obs = env.unwrapped.observation()
    seen = []
    for backend in (SimBackend, WorldModelBackend):
        real_step = backend.step
        monkeypatch.setattr(backend, "step", lambda self, actions, _step=real_step, _kind=backend.__name__: (
            seen.append((_kind, env.unwrapped.is_sealed)) or _step(self, actions)))
    before = env.unwrapped.get_sim_state()
    planner.plan(env.unwrapped, obs, bench.NoisyReach([0.3, 0.0, 0.05], seed=0), 2, num_candidates=2,
                 temperature=1.0)
    assert env.unwrapped.get_sim_state().equals(before) and not env.unwrapped.is_sealed
    imagined = kind.startswith("world_model") or kind.endswith("_wm")
    assert {k for k, _ in seen} >= ({"WorldModelBackend"} if imagined else {"SimBackend"})
    assert all(sealed == (k == "WorldModelBackend") for k, sealed in seen), seen
    env.close()
