"""World-model planning on a tiny (untrained) dynamics model: batching, scoring, errors."""

import types

import numpy as np
import pytest
import torch
from counting_model import CountingModel, PointMassModel
from sim_probe import probe_simulator

from sitcom_gym.planning.base import Rollouts, replicate_observation
from sitcom_gym.planning.factory import WorldModelPlanner
from sitcom_gym.planning.imagined import WorldModelBackend, make_world_model_env
from sitcom_gym.planning.rewards import EnvReward, OracleReward, task_reward_of
from sitcom_gym.planning.trajopt import SamplingPlanner


@pytest.fixture(scope="module")
def tiny_model():
    from sitcom_gym.world_model import PatchDynamicsModel, PatchTransformerConfig

    torch.manual_seed(0)
    model = PatchDynamicsModel(PatchTransformerConfig(image_size=64, patch_size=16, dim=32, heads=2, encoder_layers=1,
                                                      decoder_layers=1))
    for head in (model.patch_head, model.state_head):  # move away from the identity init
        torch.nn.init.normal_(head.weight, std=0.01)
    return model.eval()


def test_world_model_plan_is_batched_and_oracle_scored(carrot_env, policy, tiny_model):
    obs, _ = carrot_env.reset(seed=0)
    env = carrot_env.unwrapped
    before = env.get_sim_state()
    wm_env = make_world_model_env(carrot_env, tiny_model)
    counting = CountingModel(tiny_model)
    wm_env.model = counting
    from sitcom_gym.planning.rewards import RecordingReward

    planner = WorldModelPlanner(wm_env, reward=RecordingReward("oracle"))
    first = policy.sample(replicate_observation(obs, 5), 1.0)
    policy.calls = 0
    result = planner.plan_first_actions(env, obs, first, policy, horizon=4, return_rollouts=True)
    assert counting.batches == [5, 5, 5, 5]  # horizon batched passes, not n x horizon
    states = planner.reward.last.states  # the predicted proprio state of every imagined step
    assert states.shape == (5, 5, 7)
    np.testing.assert_array_equal(states[:, 0], np.repeat(obs["state"][None], 5, 0))
    np.testing.assert_array_equal(states[:, -1], result.info["final_states"])
    assert policy.calls == 3
    assert result.actions.shape == (5, 4, 7) and result.frames.shape == (5, 5, 64, 64, 3)
    np.testing.assert_array_equal(result.actions[:, 0], first)
    assert env.get_sim_state().equals(before)  # oracle replay restored the real state
    # oracle scores = replaying the imagined plans in the simulator
    expected = OracleReward().score(Rollouts(initial_obs=obs, actions=result.actions, real_env=env))
    np.testing.assert_array_equal(result.scores, expected)


def test_wrapper_world_model_planner(carrot_env, policy, tiny_model):
    import sitcom_gym

    wrapped = sitcom_gym.SITCOM(carrot_env, policy, planner="world_model", world_model=make_world_model_env(
        carrot_env, tiny_model), num_candidates=3, horizon=2)
    obs, _ = wrapped.reset(seed=0)
    before = carrot_env.unwrapped.get_sim_state()
    _, _, _, _, info = wrapped.step(None)
    out = info["sitcom"]
    # the scores are the default reward's (oracle: the candidates replayed in the simulator from the
    # decision's state), and the best of them is executed
    after = carrot_env.unwrapped.get_sim_state()
    carrot_env.unwrapped.set_sim_state(before)  # the oracle replays from the env's state: the decision's
    replayed = OracleReward().score(Rollouts(initial_obs=obs, actions=out["candidate_actions"],
                                             real_env=carrot_env.unwrapped))
    carrot_env.unwrapped.set_sim_state(after)
    np.testing.assert_array_equal(out["candidate_scores"], replayed)
    assert len(np.unique(replayed)) == 3 and out["chosen_index"] == int(np.argmax(replayed))
    np.testing.assert_array_equal(out["executed_actions"], out["candidate_actions"][out["chosen_index"]])


def test_a_world_model_reading_history_plans_from_the_robots_last_step(carrot_env, policy, monkeypatch):
    """What the robot reports of its last step (robot_feedback) reaches the model, not the observation:
    the same real state imagines otherwise without it."""
    import dataclasses

    import sitcom_gym
    from sitcom_gym.catalog import CONTROLLER_TARGET_KEY, PREVIOUS_ACTION_KEY, PREVIOUS_STATE_KEY
    from sitcom_gym.world_model import ConvDynamicsModel, ConvFiLMConfig

    torch.manual_seed(0)
    model = ConvDynamicsModel(ConvFiLMConfig(image_size=64, patch_size=8, channels=8, encoder_blocks=0,
                                             middle_blocks=1, decoder_blocks=0, cond_dim=16, history=True))
    torch.nn.init.normal_(model.state_head[-1].weight, std=0.05)
    torch.nn.init.normal_(model.history_in.weight, std=0.5)
    wm_env = make_world_model_env(carrot_env, model.eval())
    wrapped = sitcom_gym.SITCOM(carrot_env, policy, planner="world_model", world_model=wm_env, num_candidates=2,
                                horizon=2, execute=1)
    obs, _ = wrapped.reset(seed=0)
    obs, *_ = wrapped.step(None)  # one real step: the robot now reports it
    real = carrot_env.unwrapped
    feedback = real.robot_feedback()
    assert not set(obs) - {"image", "state", "instruction"}  # nothing travels inside the observation
    seen = []
    real_reset = wm_env.reset_from_observation
    monkeypatch.setattr(wm_env, "reset_from_observation", lambda o, n: seen.append(o) or real_reset(o, n))
    planner = wrapped.planner
    first = policy.sample(replicate_observation(obs, 2), 1.0)
    with_step = planner.plan_first_actions(real, obs, first, policy, 2).info["final_states"]
    np.testing.assert_array_equal(seen[0][PREVIOUS_ACTION_KEY], feedback.last_action)
    np.testing.assert_array_equal(seen[0][PREVIOUS_STATE_KEY], feedback.last_action_state)
    np.testing.assert_array_equal(seen[0][CONTROLLER_TARGET_KEY], feedback.target_position)
    monkeypatch.setattr(real, "robot_feedback",
                        lambda: dataclasses.replace(feedback, last_action=None, last_action_state=None))
    without = planner.plan_first_actions(real, obs, first, policy, 2).info["final_states"]
    assert PREVIOUS_ACTION_KEY not in seen[1]
    monkeypatch.undo()
    again = planner.plan_first_actions(real, obs, first, policy, 2).info["final_states"]
    np.testing.assert_array_equal(again, with_step)
    assert not np.allclose(without, with_step)


def test_frame_size_mismatch_is_rejected(tiny_model):
    import gymnasium as gym

    import sitcom_gym

    env = gym.make("WidowX-PutCarrotOnPlate-v0", image_size=32)
    with pytest.raises(ValueError, match="64"):
        sitcom_gym.SITCOM(env, lambda o: np.zeros(7, np.float32), planner="world_model", world_model=tiny_model)
    env.close()


def _point_mass_objective(state, target):
    """Normalised distance of the imagined pose (state[:6]) to a target: the planners' objective."""
    from sitcom_gym.envs.base import ACTION_HIGH

    return -((state[..., :6] - target) / torch.from_numpy(ACTION_HIGH[:6])).norm(dim=-1)


@pytest.mark.parametrize("method", ["cem", pytest.param("mppi", marks=pytest.mark.xfail(
    strict=True, reason="SamplingPlanner's MPPI (temperature 1 on raw scores, last population) measured -0.68 "
                        "against random's -0.77: its weights are nearly uniform at this score scale"))])
def test_sampling_planners_beat_random_sampling_at_the_same_budget(tiny_model, method):
    """CEM/MPPI on a WorldModelEnv with known dynamics reach a better objective than the best of
    as many uniformly random actions as they evaluate."""
    import gymnasium as gym

    from sitcom_gym.envs.base import ACTION_HIGH
    from sitcom_gym.world_model.env import WorldModelEnv

    iterations, candidates = 3, 32
    obs = {"image": np.zeros((64, 64, 3), np.uint8), "state": np.zeros(7, np.float32), "instruction": "reach"}
    # the planner reads only the action space of the real env; the rollouts are all imagined
    real_env = types.SimpleNamespace(action_space=gym.spaces.Box(-ACTION_HIGH, ACTION_HIGH, dtype=np.float32))
    rng = np.random.default_rng(0)
    planned, sampled = [], []
    for k in range(6):
        target = torch.from_numpy((rng.uniform(-0.8, 0.8, 6) * ACTION_HIGH[:6]).astype(np.float32))
        wm_env = WorldModelEnv(PointMassModel(tiny_model), reward_fn=lambda p, s, a: _point_mass_objective(s, target))
        planner = SamplingPlanner(WorldModelBackend(wm_env), EnvReward(), method=method, iterations=iterations,
                                  elites=4, seed=k)
        plan = planner.plan(real_env, obs, None, 1, num_candidates=candidates, temperature=1.0)
        action = plan.actions[plan.best_index]
        assert action.shape == (1, 7) and np.all(np.abs(action) <= ACTION_HIGH + 1e-6)
        planned.append(float(_point_mass_objective(torch.from_numpy(action), target)))
        random = np.random.default_rng(k).uniform(-ACTION_HIGH, ACTION_HIGH, (iterations * candidates, 7))
        sampled.append(float(_point_mass_objective(torch.from_numpy(random.astype(np.float32)), target).max()))
    planned, sampled = np.array(planned), np.array(sampled)
    # measured (mean objective): CEM -0.29, random -0.77 (CEM with init_std 0.5: -0.42, worse than
    # random on one target; torchrl's CEM/MPPI in normalised actions gave -0.31 / -0.28)
    assert planned.mean() > sampled.mean() + 0.35 and (planned > sampled).all(), (planned, sampled)


def test_learned_reward_planning_makes_no_simulator_call(carrot_env, policy, tiny_model, monkeypatch):
    import sitcom_gym

    wrapped = sitcom_gym.SITCOM(carrot_env, policy, planner="world_model", reward="learned", num_candidates=4,
                                horizon=3, world_model=make_world_model_env(carrot_env, tiny_model))
    wrapped.reset(seed=0)
    calls = probe_simulator(carrot_env, monkeypatch)
    plans = []
    real_plan = wrapped.planner.plan
    monkeypatch.setattr(wrapped.planner, "plan", lambda *a, **k: plans.append(dict(calls)) or real_plan(*a, **k))
    for _ in range(2):
        _, _, _, _, info = wrapped.step(None)
        assert np.isfinite(info["sitcom"]["candidate_scores"]).all() and info["sitcom"]["executed_actions"].shape == (3, 7)
    executed = 6
    # the real env only ran the executed actions (one step = one advance + one render); planning touched nothing
    assert calls == {"step": executed, "advance": executed, "_render": executed, "set_sim_state": 0,
                     "get_sim_state": 0}
    assert plans == [dict.fromkeys(calls, 0), {**dict.fromkeys(calls, 0), "step": 3, "advance": 3, "_render": 3}]


def test_oracle_scoring_makes_exactly_the_documented_replays(carrot_env, policy, tiny_model, monkeypatch):
    obs, _ = carrot_env.reset(seed=1)
    env = carrot_env.unwrapped
    before = env.get_sim_state()
    planner = WorldModelPlanner(make_world_model_env(carrot_env, tiny_model), reward="oracle")
    n, horizon = 5, 4
    first = policy.sample(replicate_observation(obs, n), 1.0)
    calls = probe_simulator(carrot_env, monkeypatch)
    result = planner.plan_first_actions(env, obs, first, policy, horizon)
    # one snapshot of the start, then per candidate and step one restore, one unrendered step, one
    # snapshot, and a final restore: n x horizon simulator steps, no frame rendered
    assert calls == {"get_sim_state": 1 + n * horizon, "set_sim_state": n * horizon + 1, "advance": n * horizon,
                     "step": 0, "_render": 0}
    assert env.get_sim_state().equals(before)
    # the scores are the task rewards of the rendered replays (stepping with frames gives the same states)
    for i in range(n):
        env.set_sim_state(before)
        for a in result.actions[i]:
            *_, info = env.step(a)
        assert result.scores[i] == task_reward_of(info)
    env.set_sim_state(before)


class RecordingReward:
    """Scores zero and keeps the rollouts it was given."""

    def __init__(self):
        self.seen = []

    def score(self, rollouts):
        self.seen.append(rollouts)
        return np.zeros(rollouts.num_candidates)


class RecordingOracle(OracleReward):
    def __init__(self):
        self.seen = []

    def score(self, rollouts):
        self.seen.append(rollouts)
        return super().score(rollouts)


def test_only_the_oracle_reward_receives_the_real_env(carrot_env, policy, tiny_model):
    from sitcom_gym.planning.factory import EnvSimPlanner

    obs, _ = carrot_env.reset(seed=2)
    env = carrot_env.unwrapped
    first = policy.sample(replicate_observation(obs, 2), 1.0)
    wm_env = make_world_model_env(carrot_env, tiny_model)
    for make_planner in (lambda r: WorldModelPlanner(wm_env, reward=r), lambda r: EnvSimPlanner(reward=r)):
        other, oracle = RecordingReward(), RecordingOracle()
        make_planner(other).plan_first_actions(env, obs, first, policy, 2)
        make_planner(oracle).plan_first_actions(env, obs, first, policy, 2)
        (given,), (replayed,) = other.seen, oracle.seen
        assert given.real_env is None and replayed.real_env is env


def test_a_policy_that_reads_the_simulator_cannot_propose_for_imagination(carrot_env, tiny_model):
    import sitcom_gym
    from sitcom_gym.envs.expert import ScriptedExpert

    expert = ScriptedExpert(carrot_env)
    wm = make_world_model_env(carrot_env, tiny_model)
    for proposer in (expert, expert.act):
        with pytest.raises(ValueError, match="reads the simulator's state"):
            sitcom_gym.SITCOM(carrot_env, proposer, planner="world_model", world_model=wm)
    sitcom_gym.SITCOM(carrot_env, expert.act, planner="envsim")  # the simulator itself: nothing to leak


@pytest.mark.parametrize("greedy_candidate", [False, True])
def test_a_closure_that_reads_the_simulator_fails_loudly_when_planning_imagines(carrot_env, tiny_model,
                                                                                 greedy_candidate):
    """A function calling the expert declares nothing, so construction accepts it; its first read of the
    real env during world-model planning raises, naming the read, and leaves the env as it was."""
    import sitcom_gym
    from sitcom_gym.envs.base import SimulatorSealedError
    from sitcom_gym.envs.expert import ScriptedExpert

    expert = ScriptedExpert(carrot_env)
    wrapped = sitcom_gym.SITCOM(carrot_env, lambda o: expert.act(o), planner="world_model", num_candidates=2,
                                horizon=2, world_model=make_world_model_env(carrot_env, tiny_model),
                                greedy_candidate=greedy_candidate)
    wrapped.reset(seed=0)
    env = carrot_env.unwrapped
    before = env.get_sim_state()
    with pytest.raises(SimulatorSealedError, match="env.object_poses reads the object poses, but the real env is "
                                                   "sealed for world-model planning"):
        wrapped.step(None)
    assert not env.is_sealed and env.get_sim_state().equals(before)
    envsim = sitcom_gym.SITCOM(carrot_env, lambda o: expert.act(o), planner="envsim", num_candidates=2, horizon=2)
    envsim.reset(seed=0)
    envsim.step(None)  # EnvSim is not sealed: the expert reads the simulator it plans in


def test_wrapper_cem_plans_with_the_learned_reward_on_the_world_model(carrot_env, policy, tiny_model):
    import sitcom_gym
    from sitcom_gym.planning.reward_ranker import RankerReward

    wrapped = sitcom_gym.SITCOM(carrot_env, policy, planner="world_model", algorithm="cem", reward="learned",
                                world_model=tiny_model, num_candidates=4, horizon=2)
    planner = wrapped.planner
    assert isinstance(planner, SamplingPlanner) and isinstance(planner.backend, WorldModelBackend)
    assert isinstance(planner.reward, RankerReward) and planner.method == "cem"
    planner.iterations = 1  # keep the test fast
    from sitcom_gym.planning.rewards import RecordingReward

    planner.reward = RecordingReward("learned")  # the same reward, keeping the rollouts it scores
    wrapped.reset(seed=0)
    policy.calls = 0
    _, _, _, _, info = wrapped.step(None)
    assert policy.calls == 0  # CEM samples its own actions
    out = info["sitcom"]
    assert out["candidate_actions"].shape == (4, 2, 7)
    # the scores are a fresh learned reward's on the imagined rollouts of these candidates
    imagined = planner.reward.last
    assert imagined.real_env is None and imagined.final_infos is None  # imagined, not simulated
    np.testing.assert_array_equal(imagined.actions, out["candidate_actions"])
    scores = RankerReward().score(imagined)
    np.testing.assert_array_equal(out["candidate_scores"], scores)
    assert len(np.unique(scores)) == 4 and out["chosen_index"] == int(np.argmax(scores))
    np.testing.assert_array_equal(out["executed_actions"], out["candidate_actions"][out["chosen_index"]])
