"""The project as the ecosystem's own tools see it: Gymnasium's and SB3's env checkers, TorchRL's
GymWrapper and spec checker. Kept small (random or scripted policies, n=2, horizon 2)."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

import sitcom_gym

from planning.reach_policy import ReachPolicy

SMALL = dict(policy="random", num_candidates=2, horizon=2)


@pytest.fixture(autouse=True)
def quiet_checker_advice():
    # The checkers advise (wrapped env, unbounded state box, asymmetric actions); their errors still raise.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        yield


@pytest.mark.parametrize("env_id", ["SITCOM-PutCarrot-v0", "WidowX-StackGreenOnYellow-v0"])
def test_gymnasium_check_env(env_id):
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id, **(SMALL if env_id.startswith("SITCOM") else {}))
    check_env(env)
    env.close()


def test_sb3_check_env_on_the_observation_without_the_instruction():
    from stable_baselines3.common.env_checker import check_env

    env = gym.wrappers.FilterObservation(gym.make("SITCOM-PutCarrot-v0", **SMALL), ["image", "state"])
    check_env(env)
    assert set(env.observation_space.spaces) == {"image", "state"}
    env.close()


def test_torchrl_gym_wrapper_rollout():
    from torchrl.envs import GymWrapper

    env = GymWrapper(gym.make("SITCOM-PutCarrot-v0", **SMALL))
    td = env.rollout(3)
    assert td.batch_size == (3,) and td["next", "image"].shape == (3, 64, 64, 3)
    assert list(td["instruction"]) == ["put carrot on plate"] * 3
    assert np.isfinite(td["next", "reward"].numpy()).all()
    env.close()


def test_torchrl_check_env_specs_on_the_world_model_env():
    import torch
    from torchrl.envs.utils import check_env_specs

    from sitcom_gym.world_model import PatchDynamicsModel, PatchTransformerConfig, WorldModelEnv

    torch.manual_seed(0)
    model = PatchDynamicsModel(PatchTransformerConfig(image_size=16, patch_size=8, dim=16, heads=2,
                                                      encoder_layers=1, decoder_layers=1))
    env = WorldModelEnv(model, reward_fn=lambda pixels, state, action: -state[:, :3].norm(dim=-1),
                        instruction="put carrot on plate")
    check_env_specs(env)
    assert env.rollout(2)["next", "pixels"].shape == (2, 16, 16, 3)


class _RecordingPlanner:
    """Delegates to the wrapper's planner and keeps a copy of every observation it was handed."""

    def __init__(self, planner):
        self.planner, self.seen = planner, []

    def plan(self, real_env, obs, *args, **kwargs):
        import copy

        self.seen.append(copy.deepcopy(obs))
        return self.planner.plan(real_env, obs, *args, **kwargs)


def _two_plans(mutate: bool):
    env = sitcom_gym.SITCOM(gym.make("WidowX-PutCarrotOnPlate-v0", image_size=64), ReachPolicy(seed=1),
                            num_candidates=3, horizon=2, execute=1)
    env.planner = recorder = _RecordingPlanner(env.planner)
    plans = []
    obs, _ = env.reset(seed=90000)
    for _ in range(2):
        if mutate:  # what a caller (or TorchRL's GymWrapper) may do to what it was handed
            obs["image"][:] = 0
            obs["state"][:] = 9.0
            obs["instruction"] = "stack the green block on the yellow block"
        obs, *_, info = env.step(None)
        plans.append(info["sitcom"]["candidate_actions"].copy())
        if mutate:
            info["sitcom"]["candidate_actions"][:] = 0.5  # holds the executed action: the next plan's history
            info["sitcom"]["executed_actions"][:] = 0.5
    env.close()
    return plans, recorder.seen


def test_changing_a_returned_observation_in_place_does_not_change_the_next_plan():
    (plans, seen), (plans_mutated, seen_mutated) = _two_plans(mutate=False), _two_plans(mutate=True)
    for a, b in zip(plans, plans_mutated):
        np.testing.assert_array_equal(a, b)
    assert len(seen) == len(seen_mutated) == 2
    for a, b in zip(seen, seen_mutated):
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
