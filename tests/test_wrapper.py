"""The SITCOM wrapper: planning semantics, execution, adapters and constructor errors."""

import time

import gymnasium as gym
import numpy as np
import pytest

import sitcom_gym
from sitcom_gym.planning.base import PlanResult
from sitcom_gym.planning.factory import EnvSimPlanner

from planning.reach_policy import NoisyReachPolicy, ReachPolicy


def make_env(**kwargs):
    return gym.make("WidowX-PutCarrotOnPlate-v0", image_size=64, **kwargs)


class RecordingPlanner(EnvSimPlanner):
    """EnvSim that remembers what it was asked and checks the real env is untouched."""

    def __init__(self):
        super().__init__()
        self.calls = []

    def plan(self, real_env, obs, policy, horizon, **kwargs):
        before = real_env.get_sim_state()
        result = super().plan(real_env, obs, policy, horizon, **kwargs)
        self.calls.append({"obs": obs, "first_actions": result.actions[:, 0].copy(), "horizon": horizon,
                           "unchanged": real_env.get_sim_state().equals(before), "result": result,
                           "feedback": real_env.robot_feedback()})
        return result


@pytest.fixture(scope="module")
def env():
    e = make_env()
    yield e
    e.close()


def test_lazy_export_and_cheap_import():
    import subprocess
    import sys

    code = "import sys, sitcom_gym; assert 'torch' not in sys.modules and 'mujoco' not in sys.modules; print('ok')"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip() == "ok"
    from sitcom_gym.wrapper import SITCOM

    assert sitcom_gym.SITCOM is SITCOM


def test_step_plans_and_executes_argmax(env):
    planner = RecordingPlanner()
    wrapped = sitcom_gym.SITCOM(env, ReachPolicy(), planner=planner, num_candidates=4, horizon=3,
                                record_timings=True)
    wrapped.reset(seed=0)
    start = env.unwrapped.get_sim_state()
    own = np.array([0.02, 0.0, -0.01, 0, 0, 0, 1], np.float32)
    started = time.perf_counter()
    obs, reward, terminated, truncated, info = wrapped.step(own)
    wall_seconds = time.perf_counter() - started
    timings, info = info["sitcom"].pop("timings"), dict(info, **info["sitcom"])
    call = planner.calls[-1]
    assert call["unchanged"]  # planning left the real simulator bit-identical
    np.testing.assert_array_equal(call["first_actions"][0], own)  # the caller's action is a candidate
    assert call["first_actions"].shape == (4, 7) and len(np.unique(call["first_actions"], axis=0)) == 4
    scores = info["candidate_scores"]
    assert scores.shape == (4,) and info["chosen_index"] == int(np.argmax(scores))
    np.testing.assert_array_equal(info["executed_actions"], info["candidate_actions"][info["chosen_index"]])
    assert info["executed_actions"].shape == (3, 7)
    # the planner's rollouts are part of planning; planning and execution are parts of the step
    assert 0 < timings["planner"]["rollout"] <= timings["planning"]
    assert 0 < timings["execution"] and timings["planning"] + timings["execution"] <= wall_seconds
    for flag in ("is_success", "is_grasped", "partial_success"):
        assert flag in info
    # the real env ran the chosen sequence: replaying it from the start reproduces obs and reward
    env.unwrapped.set_sim_state(start)
    total = 0.0
    for a in info["executed_actions"]:
        o, r, *_ = env.unwrapped.step(a)
        total += r
    np.testing.assert_array_equal(o["image"], obs["image"])
    assert total == pytest.approx(reward, abs=1e-12)
    assert reward != 0 and not terminated and not truncated


def _episode_return(seed: int, plan: bool, steps: int = 15):
    e = make_env(max_episode_steps=steps)
    policy = NoisyReachPolicy(seed=seed)
    env = sitcom_gym.SITCOM(e, policy, num_candidates=4, horizon=3) if plan else e
    obs, _ = env.reset(seed=seed)
    policy.seed(seed)
    policy.goal = e.unwrapped.object_poses()["source"][0] + np.array([0.0, 0.0, 0.03])  # above the carrot
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(None if plan else policy.act(obs))
        total, done = total + reward, terminated or truncated
    distance = float(np.linalg.norm(obs["state"][:3] - policy.goal))
    env.close()
    return total, distance


def test_envsim_lifts_a_noisy_policy_on_fixed_seeds():
    """The headline claim, small: SITCOM-EnvSim (n=4, l=3) with a deliberately noisy reaching policy
    earns more task reward than the same policy alone, on the same seeds and step budget."""
    alone = np.array([_episode_return(seed, plan=False) for seed in range(3)])
    planned = np.array([_episode_return(seed, plan=True) for seed in range(3)])
    # measured: return -3.46 alone vs -2.08 planned (mean of 3), final gap 9.0 vs 5.5 cm
    assert planned[:, 0].mean() > alone[:, 0].mean() + 0.5, (alone, planned)
    assert planned[:, 1].mean() < alone[:, 1].mean(), (alone, planned)


def test_n1_temperature0_executes_what_the_policy_would(env):
    policy = ReachPolicy()
    wrapped = sitcom_gym.SITCOM(env, policy, num_candidates=1, horizon=4, temperature=0.0)
    wrapped.reset(seed=3)
    start = env.unwrapped.get_sim_state()
    _, _, _, _, info = wrapped.step(None)
    env.unwrapped.set_sim_state(start)
    o = env.unwrapped.observation()
    for executed in info["sitcom"]["executed_actions"]:
        expected = policy.act(o)
        np.testing.assert_array_equal(executed, expected)
        o, *_ = env.unwrapped.step(expected)
    assert len(info["sitcom"]["executed_actions"]) == 4


def test_rollout_temperature_samples_the_actions_after_the_first(env):
    from sitcom_gym.wrapper import make_planner

    own = np.array([0.02, 0.0, -0.01, 0, 0, 0, 1], np.float32)
    plans = {}
    for rollout_temperature in (0.0, 1.0):
        policy = ReachPolicy(seed=1)
        planner = make_planner("envsim", env, rollout_temperature=rollout_temperature)
        obs, _ = env.reset(seed=4)
        before = env.unwrapped.get_sim_state()
        plans[rollout_temperature] = planner.plan(env.unwrapped, obs, policy, 4, num_candidates=1, temperature=1.0,
                                                  action=own).actions[0]
        assert env.unwrapped.get_sim_state().equals(before)  # planning left the real simulator bit-identical
    # greedy follow-ups are the policy's act along the plan (Algorithm 1); sampled ones are not
    o, *_ = env.unwrapped.step(own)
    for planned in plans[0.0][1:]:
        np.testing.assert_array_equal(planned, policy.act(o))
        o, *_ = env.unwrapped.step(planned)
    np.testing.assert_array_equal(plans[1.0][0], own)
    assert np.abs(plans[1.0][1:] - plans[0.0][1:]).max() > 1e-3
    # the first actions follow `temperature` alone: greedy first actions, sampled rollouts
    wrapped = sitcom_gym.SITCOM(env, ReachPolicy(seed=2), num_candidates=3, horizon=4, temperature=0.0,
                                rollout_temperature=1.0)
    assert wrapped.planner.rollout_temperature == 1.0
    wrapped.reset(seed=4)
    candidates = wrapped.step(None)[4]["sitcom"]["candidate_actions"]
    assert np.array_equal(candidates[0, 0], candidates[1, 0]) and np.array_equal(candidates[0, 0], candidates[2, 0])
    assert np.abs(candidates[0, 1:] - candidates[1, 1:]).max() > 1e-3


def test_rollout_temperature_errors(env):
    policy = ReachPolicy()
    for bad in (-0.5, float("inf"), "hot"):
        with pytest.raises(ValueError, match="rollout_temperature"):
            sitcom_gym.SITCOM(env, policy, rollout_temperature=bad)
    with pytest.raises(ValueError, match="applies to the policy-guided algorithm \\('sitcom'\\); CEM rolls out"):
        sitcom_gym.SITCOM(env, policy, planner="world_model", algorithm="cem", rollout_temperature=0.5)
    with pytest.raises(ValueError, match="applies to a named backend; a planner object \\(EnvSimPlanner\\)"):
        sitcom_gym.SITCOM(env, policy, planner=EnvSimPlanner(), rollout_temperature=0.5)
    # a planner object takes its own
    assert sitcom_gym.SITCOM(env, policy, planner=EnvSimPlanner(rollout_temperature=0.5)).planner.rollout_temperature \
        == 0.5


def test_greedy_candidate_is_one_of_the_first_actions(env):
    planner = RecordingPlanner()
    policy = ReachPolicy(seed=5)
    wrapped = sitcom_gym.SITCOM(env, policy, planner=planner, num_candidates=4, horizon=3, temperature=2.0,
                                greedy_candidate=True)
    obs, _ = wrapped.reset(seed=6)
    greedy = policy.act(obs)
    obs = wrapped.step(None)[0]
    first = planner.calls[-1]["first_actions"]
    np.testing.assert_array_equal(first[0], greedy)
    assert all(np.abs(a - greedy).max() > 1e-3 for a in first[1:])  # the other three are sampled
    assert planner.calls[-1]["unchanged"]
    # a caller's own action takes the greedy action's place: the greedy action is not proposed
    own = np.array([0.01, -0.01, 0.0, 0, 0, 0, 1], np.float32)
    greedy = policy.act(obs)
    wrapped.step(own)
    first = planner.calls[-1]["first_actions"]
    np.testing.assert_array_equal(first[0], own)
    assert all(np.abs(a - greedy).max() > 1e-3 for a in first)


def test_greedy_candidate_errors(env):
    policy = ReachPolicy()
    with pytest.raises(ValueError, match="greedy_candidate must be a bool, got 'yes'"):
        sitcom_gym.SITCOM(env, policy, greedy_candidate="yes")
    for kwargs in (dict(planner="world_model", algorithm="cem"), dict(planner="envsim", algorithm="mppi")):
        with pytest.raises(ValueError, match="greedy_candidate applies to the policy-guided algorithm"):
            sitcom_gym.SITCOM(env, policy, greedy_candidate=True, **kwargs)


@pytest.mark.parametrize("name", ["cem", "mppi"])
def test_the_removed_planner_shorthands_name_the_new_spelling(env, name):
    """0.1.0's planner="cem" meant CEM on the world model with the learned reward, which is not what
    sitcom-eval's sitcom-cem is (CEM in the simulator, task reward): both spellings are named."""
    from sitcom_gym.wrapper import make_planner

    message = (f"planner='{name}' is no longer a shorthand.*planner='world_model', algorithm='{name}', "
               f"reward='learned'; sitcom-eval's sitcom-{name} .* is planner='envsim', algorithm='{name}'")
    for kwargs in ({}, dict(greedy_candidate=True), dict(algorithm="cem")):
        with pytest.raises(ValueError, match=message):
            sitcom_gym.SITCOM(env, ReachPolicy(), planner=name, **kwargs)
    with pytest.raises(ValueError, match=message):
        make_planner(name, env)


def test_execute_k_replans_after_k_steps(env):
    planner = RecordingPlanner()
    wrapped = sitcom_gym.SITCOM(env, ReachPolicy(), planner=planner, num_candidates=3, horizon=5, execute=2)
    wrapped.reset(seed=1)
    _, _, _, _, info1 = wrapped.step(None)
    out1 = info1["sitcom"]
    assert len(out1["executed_actions"]) == 2
    np.testing.assert_array_equal(out1["executed_actions"], out1["candidate_actions"][out1["chosen_index"], :2])
    assert env._elapsed_steps == 2
    _, _, _, _, info2 = wrapped.step(None)
    assert len(planner.calls) == 2 and env._elapsed_steps == 4
    assert info2["sitcom"]["candidate_actions"].shape == (3, 5, 7)


def test_the_planner_sees_the_observation_and_the_robot_reports_the_last_real_step():
    class KeyRecordingPolicy(ReachPolicy):
        seen = []

        def sample(self, obs_batch, temperature=1.0):
            self.seen.append(set(obs_batch))
            return super().sample(obs_batch, temperature)

    class StepRecorder(gym.Wrapper):  # the (action, state it was taken in) of every real step, and the
        steps, targets = [], []  # controller's target after the reset and after every step

        def reset(self, **kwargs):
            self.obs, info = self.env.reset(**kwargs)
            self.targets.append(self.env.unwrapped.controller_target()[0].copy())
            return self.obs, info

        def step(self, action):
            self.steps.append((np.asarray(action).copy(), self.obs["state"].copy()))
            self.obs, *rest = self.env.step(action)
            self.targets.append(self.env.unwrapped.controller_target()[0].copy())
            return (self.obs, *rest)

    real = StepRecorder(make_env(max_episode_steps=7))
    planner, policy = RecordingPlanner(), KeyRecordingPolicy()
    wrapped = sitcom_gym.SITCOM(real, policy, planner=planner, num_candidates=3, horizon=4, execute=3)
    wrapped.reset(seed=2)
    wrapped.step(None)
    first = planner.calls[0]["feedback"]
    assert first.last_action is None and first.last_action_state is None  # an episode's first step
    # the controller's target, from reset on
    np.testing.assert_allclose(first.target_position, real.targets[0], atol=1e-6)
    for call in range(1, 3):  # after real steps 3 and 6
        wrapped.step(None)
        action, state = real.steps[3 * call - 1]
        feedback = planner.calls[call]["feedback"]
        np.testing.assert_array_equal(feedback.last_action, action)
        np.testing.assert_array_equal(feedback.last_action_state, state)
        np.testing.assert_allclose(feedback.target_position, real.targets[3 * call], atol=1e-6)
    assert not np.allclose(real.targets[0], real.targets[6])  # the steps moved it
    assert len(real.steps) == 7  # the time limit ended the last chunk after one of its three steps
    observed = {"image", "state", "instruction"}
    assert all(set(call["obs"]) == observed for call in planner.calls)  # nothing travels inside the observation
    assert all(keys == observed for keys in policy.seen)
    wrapped.reset(seed=2)  # a new episode has no previous step
    wrapped.step(None)
    assert planner.calls[3]["feedback"].last_action is None
    real.close()


def test_stops_when_the_real_episode_ends():
    e = gym.make("WidowX-PutCarrotOnPlate-v0", image_size=64, max_episode_steps=5)
    wrapped = sitcom_gym.SITCOM(e, ReachPolicy(), num_candidates=2, horizon=3)
    wrapped.reset(seed=0)
    _, _, _, truncated, info = wrapped.step(None)
    assert not truncated and len(info["sitcom"]["executed_actions"]) == 3
    _, _, _, truncated, info = wrapped.step(None)  # only 2 steps left: planned and executed 2
    out = info["sitcom"]
    assert truncated and len(out["executed_actions"]) == 2 and out["candidate_actions"].shape[1] == 2
    e.close()


def test_return_rollouts(env):
    wrapped = sitcom_gym.SITCOM(env, ReachPolicy(), num_candidates=2, horizon=2, return_rollouts=True)
    obs, _ = wrapped.reset(seed=0)
    _, _, _, _, info = wrapped.step(None)
    assert info["sitcom"]["rollouts"].shape == (2, 3, 64, 64, 3) and info["sitcom"]["rollouts"].dtype == np.uint8
    np.testing.assert_array_equal(info["sitcom"]["rollouts"][:, 0], np.stack([obs["image"]] * 2))
    wrapped_plain = sitcom_gym.SITCOM(env, ReachPolicy(), num_candidates=2, horizon=2)
    wrapped_plain.reset(seed=0)
    assert "rollouts" not in wrapped_plain.step(None)[4]["sitcom"]


def test_wraps_a_callable(env):
    own = np.array([0.01, 0, 0, 0, 0, 0, 1], np.float32)
    calls = []

    def fn(obs):
        calls.append(np.asarray(obs["state"]).copy())
        return own

    wrapped = sitcom_gym.SITCOM(env, fn, num_candidates=3, horizon=2)
    obs, _ = wrapped.reset(seed=0)
    before = len(calls)  # the constructor's shape probe
    _, _, _, _, info = wrapped.step(None)
    first = info["sitcom"]["candidate_actions"][:, 0]
    assert len(np.unique(first, axis=0)) == 3  # noise makes the candidates differ
    assert np.all(first >= env.action_space.low) and np.all(first <= env.action_space.high)
    # one call per candidate for the first actions (on the real observation), then one per candidate
    # for the greedy second step, on each candidate's own rolled-out observation
    proposals, rollout = calls[before:before + 3], calls[before + 3:]
    assert len(rollout) == 3 and all(np.array_equal(s, obs["state"]) for s in proposals)
    assert len({s.tobytes() for s in rollout}) == 3 and not any(np.array_equal(s, obs["state"]) for s in rollout)
    np.testing.assert_array_equal(info["sitcom"]["candidate_actions"][:, 1], np.stack([own] * 3))  # greedy: no noise


def test_wraps_an_sb3_model_trained_on_state():
    from stable_baselines3 import PPO

    train_env = gym.wrappers.TransformObservation(
        make_env(max_episode_steps=32), lambda o: o["state"], gym.spaces.Box(-np.inf, np.inf, (7,), np.float32))
    model = PPO("MlpPolicy", train_env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=128)
    assert model.num_timesteps >= 128
    e = make_env()
    wrapped = sitcom_gym.SITCOM(e, model, num_candidates=3, horizon=2)
    wrapped.reset(seed=0)
    _, reward, _, _, info = wrapped.step(None)
    assert info["sitcom"]["candidate_actions"].shape == (3, 2, 7) and np.isfinite(reward)
    # greedy rollout steps are the model's deterministic actions on the rolled-out state
    assert len(np.unique(info["sitcom"]["candidate_actions"][:, 0], axis=0)) == 3
    e.close()
    train_env.close()


def test_constructor_errors(env):
    policy = ReachPolicy()
    with pytest.raises(ValueError, match="num_candidates"):
        sitcom_gym.SITCOM(env, policy, num_candidates=0)
    with pytest.raises(ValueError, match="horizon"):
        sitcom_gym.SITCOM(env, policy, horizon=0)
    with pytest.raises(ValueError, match="temperature"):
        sitcom_gym.SITCOM(env, policy, temperature=float("nan"))
    with pytest.raises(ValueError, match="execute"):
        sitcom_gym.SITCOM(env, policy, execute=0)
    with pytest.raises(ValueError, match="planner"):
        sitcom_gym.SITCOM(env, policy, planner="magic")
    with pytest.raises(TypeError, match="get_sim_state"):
        pendulum = gym.make("Pendulum-v1")
        sitcom_gym.SITCOM(pendulum, lambda o: np.zeros(1, np.float32), planner="envsim")
    with pytest.raises(TypeError, match="policy"):
        sitcom_gym.SITCOM(env, 42)

    class SixDof(ReachPolicy):
        def sample(self, obs_batch, temperature=1.0):
            return super().sample(obs_batch, temperature)[:, :6]

    with pytest.raises(ValueError, match=r"shape \(6,\)"):
        sitcom_gym.SITCOM(env, SixDof())

    class Wants128(ReachPolicy):
        def sample(self, obs_batch, temperature=1.0):
            if np.asarray(obs_batch["image"]).shape[1:3] != (128, 128):
                raise ValueError("trained on 128x128 images")
            return super().sample(obs_batch, temperature)

    with pytest.raises(ValueError, match="cannot act on this env's observations: trained on 128x128"):
        sitcom_gym.SITCOM(env, Wants128())

    class Declared(ReachPolicy):
        action_shape = (4,)

    with pytest.raises(ValueError, match=r"\(4,\)"):
        sitcom_gym.SITCOM(env, Declared())


def test_step_errors(env):
    wrapped = sitcom_gym.SITCOM(make_env(), ReachPolicy(), num_candidates=2, horizon=2)
    with pytest.raises(RuntimeError, match="reset"):
        wrapped.step(None)
    wrapped.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        wrapped.step(np.zeros(3))
    with pytest.raises(ValueError, match="action"):
        wrapped.step(np.full(7, np.nan))


def _tiny_vla():
    import torch

    from sitcom_gym.policies.tokenizer import ActionTokenizer, WordTokenizer
    from sitcom_gym.policies.vla import CompactVLA, VLAConfig, VLAPolicy

    torch.manual_seed(0)
    words = WordTokenizer.build(["put carrot on plate"], max_length=8)
    config = VLAConfig(image_size=64, patch_size=16, d_model=32, depth=1, heads=2, vocab_size=len(words), max_words=8)
    actions = np.random.default_rng(0).uniform(-0.05, 0.05, (200, 7))
    actions[:, 6] = np.sign(actions[:, 6])
    return VLAPolicy(CompactVLA(config), ActionTokenizer.fit(actions), words, seed=0)


def test_wraps_the_vla_from_a_checkpoint_path(env, tmp_path):
    path = _tiny_vla().save(tmp_path / "tiny_vla.pt")
    wrapped = sitcom_gym.SITCOM(env, str(path), num_candidates=3, horizon=2, temperature=1.0)
    wrapped.reset(seed=0)
    start = env.unwrapped.get_sim_state()
    _, reward, _, _, info = wrapped.step(None)
    assert type(wrapped.policy).__name__ == "VLAPolicy"
    assert info["sitcom"]["candidate_actions"].shape == (3, 2, 7) and np.isfinite(reward)
    # the second executed action is the VLA's greedy action on the frame after the first
    env.unwrapped.set_sim_state(start)
    obs1, *_ = env.unwrapped.step(info["sitcom"]["executed_actions"][0])
    np.testing.assert_array_equal(info["sitcom"]["executed_actions"][1], wrapped.policy.act(obs1))
    big_env = gym.make("WidowX-PutCarrotOnPlate-v0", image_size=128)
    with pytest.raises(ValueError, match="64x64"):
        sitcom_gym.SITCOM(big_env, str(path))
    big_env.close()


def test_seeded_reset_makes_episodes_reproducible(env):
    constant = lambda obs: np.array([0.01, 0, 0, 0, 0, 0, 1], np.float32)  # noqa: E731
    for make_policy in (_tiny_vla, lambda: "random", lambda: constant):  # a Policy, a name, a function
        runs = []
        for _ in range(2):
            wrapped = sitcom_gym.SITCOM(env, make_policy(), num_candidates=3, horizon=2)
            wrapped.reset(seed=7)
            runs.append(wrapped.step(None)[4]["sitcom"]["candidate_actions"])
        np.testing.assert_array_equal(runs[0], runs[1])
        assert len(np.unique(runs[0][:, 0], axis=0)) == 3


def test_policy_names_mean_what_they_mean_in_sitcom_eval(env):
    from sitcom_gym.policies.factory import RandomPolicy

    wrapped = sitcom_gym.SITCOM(env, "random", num_candidates=2, horizon=2)
    assert isinstance(wrapped.policy, RandomPolicy)
    wrapped = sitcom_gym.SITCOM(env, "import:sitcom_gym.envs.expert:ScriptedExpert", planner="envsim",
                                num_candidates=2, horizon=2)
    assert wrapped.policy.name == "import:sitcom_gym.envs.expert:ScriptedExpert"
    with pytest.raises(ValueError, match="read env.unwrapped: a policy that proposes for imagined"):
        sitcom_gym.SITCOM(env, "import:sitcom_gym.envs.expert:ScriptedExpert", planner="world_model")


def test_each_backend_proposes_with_its_own_shipped_policy_by_default(env):
    from sitcom_gym.catalog import DEFAULT_PROPOSAL_POLICY
    from sitcom_gym.policies import load_policy

    obs, _ = env.reset(seed=3)
    acts = {}
    for backend, name in DEFAULT_PROPOSAL_POLICY.items():
        wrapped = sitcom_gym.SITCOM(env, planner=backend, num_candidates=2, horizon=2)
        acts[backend] = wrapped.policy.act(obs)
        np.testing.assert_array_equal(acts[backend], load_policy(name).act(obs))
    assert DEFAULT_PROPOSAL_POLICY == {"envsim": "sft", "world_model": "sft-imagination"}
    assert not np.array_equal(acts["envsim"], acts["world_model"])  # two different checkpoints
