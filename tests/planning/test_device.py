"""Planning on a named device: the CPU plans exactly as before, a missing device is a clear error,
and the n candidates still step as one batched forward pass."""

import numpy as np
import pytest
import torch
from counting_model import CountingModel
from reach_policy import ReachPolicy

import sitcom_gym
from sitcom_gym.devices import available_devices
from sitcom_gym.planning.imagined import make_world_model_env
from sitcom_gym.planning.rewards import make_reward
from sitcom_gym.world_model.env import WorldModelEnv

needs_no_cuda = pytest.mark.skipif(torch.cuda.is_available(), reason="checks a machine without CUDA")
NO_CUDA = f"Device 'cuda' is not available on this machine; available: {', '.join(available_devices())}."


@pytest.fixture(scope="module")
def tiny_model():
    from sitcom_gym.world_model import PatchDynamicsModel, PatchTransformerConfig

    torch.manual_seed(0)
    model = PatchDynamicsModel(PatchTransformerConfig(image_size=64, patch_size=16, dim=32, heads=2, encoder_layers=1,
                                                      decoder_layers=1))
    return model.eval()


def _plans(carrot_env, world_model, **kwargs):
    wrapped = sitcom_gym.SITCOM(carrot_env, ReachPolicy(seed=0), planner="world_model", world_model=world_model,
                                num_candidates=4, horizon=3, execute=1, **kwargs)
    wrapped.reset(seed=0)
    steps = [wrapped.step(None)[4]["sitcom"] for _ in range(2)]
    return [(s["chosen_index"], s["candidate_scores"], s["candidate_actions"]) for s in steps]


def test_device_cpu_plans_exactly_as_the_default(carrot_env, tiny_model):
    default = _plans(carrot_env, make_world_model_env(carrot_env, tiny_model))
    on_cpu = _plans(carrot_env, make_world_model_env(carrot_env, tiny_model), device="cpu")
    for (i, scores, actions), (j, cpu_scores, cpu_actions) in zip(default, on_cpu):
        assert i == j
        np.testing.assert_array_equal(scores, cpu_scores)
        np.testing.assert_array_equal(actions, cpu_actions)


def test_the_candidates_stay_one_batched_model_call_per_step(carrot_env, policy, tiny_model):
    wm_env = make_world_model_env(carrot_env, tiny_model)
    counting = wm_env.model = CountingModel(tiny_model)
    wrapped = sitcom_gym.SITCOM(carrot_env, policy, planner="world_model", world_model=wm_env, num_candidates=5,
                                horizon=4, execute=1, device="cpu")
    wrapped.reset(seed=0)
    wrapped.step(None)
    assert counting.batches == [5, 5, 5, 5]  # horizon calls of all n candidates, never n x horizon


def test_world_model_env_moves_its_model_to_the_named_device(tiny_model):
    env = WorldModelEnv(tiny_model, device="cpu")
    assert env.model.state_mean.device == torch.device("cpu")


@needs_no_cuda
def test_sitcom_on_a_missing_device_names_it_and_the_available_ones(carrot_env, policy):
    with pytest.raises(ValueError) as err:
        sitcom_gym.SITCOM(carrot_env, policy, planner="envsim", device="cuda")
    assert str(err.value) == NO_CUDA


@needs_no_cuda
def test_world_model_env_on_a_missing_device_names_it_and_the_available_ones(tiny_model):
    with pytest.raises(ValueError) as err:
        WorldModelEnv(tiny_model, device="cuda")
    assert str(err.value) == NO_CUDA


@needs_no_cuda
def test_a_named_learned_reward_on_a_missing_device_fails_before_loading(monkeypatch):
    from sitcom_gym.planning import rewards

    monkeypatch.setitem(rewards.REWARDS, "learned", lambda: pytest.fail("loaded before the device was checked"))
    with pytest.raises(ValueError) as err:
        make_reward("learned", device="cuda")
    assert str(err.value) == NO_CUDA


def test_an_unknown_device_name_is_refused(carrot_env, policy):
    with pytest.raises(ValueError, match="Unknown device 'gpu'"):
        sitcom_gym.SITCOM(carrot_env, policy, planner="envsim", device="gpu")
