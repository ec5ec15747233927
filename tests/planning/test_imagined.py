"""World-model planning on a tiny (untrained) dynamics model: batching, scoring, errors."""

import numpy as np
import pytest
import torch
from counting_model import CountingModel

from sitcom_gym.planning.base import Rollouts, replicate_observation
from sitcom_gym.planning.imagined import WorldModelPlanner, make_world_model_env
from sitcom_gym.planning.rewards import OracleReward


@pytest.fixture(scope="module")
def tiny_model():
    from sitcom_gym.world_model.dynamics import DynamicsConfig, PatchDynamicsModel

    torch.manual_seed(0)
    model = PatchDynamicsModel(DynamicsConfig(image_size=64, patch_size=16, dim=32, heads=2, encoder_layers=1,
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
    planner = WorldModelPlanner(wm_env, reward="oracle")
    first = policy.sample(replicate_observation(obs, 5), 1.0)
    policy.calls = 0
    result = planner.plan_first_actions(env, obs, first, policy, horizon=4, return_rollouts=True)
    assert counting.batches == [5, 5, 5, 5]  # horizon batched passes, not n x horizon
    assert policy.calls == 3
    assert result.actions.shape == (5, 4, 7) and result.frames.shape == (5, 5, 64, 64, 3)
    np.testing.assert_array_equal(result.actions[:, 0], first)
    assert env.get_sim_state().equals(before)  # oracle replay restored the real state
    # oracle scores = replaying the imagined plans in the simulator
    expected = OracleReward().score(Rollouts(initial_obs=obs, actions=result.actions, real_env=env,
                                             start_state=before))
    np.testing.assert_array_equal(result.scores, expected)


def test_wrapper_world_model_planner(carrot_env, policy, tiny_model):
    import sitcom_gym

    wrapped = sitcom_gym.SITCOM(carrot_env, policy, planner="world_model", world_model=make_world_model_env(
        carrot_env, tiny_model), num_candidates=3, horizon=2)
    wrapped.reset(seed=0)
    _, _, _, _, info = wrapped.step(None)
    out = info["sitcom"]
    assert out["chosen_index"] == int(np.argmax(out["candidate_scores"]))
    assert out["executed_actions"].shape == (2, 7)


def test_frame_size_mismatch_is_rejected(tiny_model):
    import gymnasium as gym

    import sitcom_gym

    env = gym.make("WidowX-PutCarrotOnPlate-v0", image_size=32)
    with pytest.raises(ValueError, match="64"):
        sitcom_gym.SITCOM(env, lambda o: np.zeros(7, np.float32), planner="world_model", world_model=tiny_model)
    env.close()


def test_wrapper_cem_shorthand_plans_with_the_learned_reward_on_the_world_model(carrot_env, policy, tiny_model):
    import sitcom_gym
    from sitcom_gym.planning.imagined import WorldModelBackend
    from sitcom_gym.planning.rewards import LearnedReward
    from sitcom_gym.planning.trajopt import SamplingPlanner

    wrapped = sitcom_gym.SITCOM(carrot_env, policy, planner="cem", world_model=tiny_model, num_candidates=4,
                                horizon=2)
    planner = wrapped.planner
    assert isinstance(planner, SamplingPlanner) and isinstance(planner.backend, WorldModelBackend)
    assert isinstance(planner.reward, LearnedReward) and planner.method == "cem"
    planner.iterations = 1  # keep the test fast
    wrapped.reset(seed=0)
    policy.calls = 0
    _, _, _, _, info = wrapped.step(None)
    assert policy.calls == 0  # CEM samples its own actions
    out = info["sitcom"]
    assert out["candidate_actions"].shape == (4, 2, 7) and np.isfinite(out["candidate_scores"]).all()
    np.testing.assert_array_equal(out["executed_actions"], out["candidate_actions"][out["chosen_index"]])
