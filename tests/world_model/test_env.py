"""WorldModelEnv: torchrl specs, batched stepping, reward slot, input checks.

CEM/MPPI planning on it (SamplingPlanner over WorldModelBackend) is tested in
tests/planning/test_imagined.py (against random sampling at the same budget).
"""

import numpy as np
import pytest
import torch
from counting_model import CountingModel
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from sitcom_gym.catalog import HISTORY_DIM
from sitcom_gym.world_model.history import advance_target
from sitcom_gym.world_model.env import WorldModelEnv


def _obs(frames, i=0):
    return {"image": frames[i], "state": np.arange(7, dtype=np.float32) * 0.01, "instruction": "put carrot on plate"}


def test_check_env_specs_and_spec_contents(tiny_model):
    env = WorldModelEnv(tiny_model, reward_fn=lambda p, s, a: -s[:, :3].norm(dim=-1))
    check_env_specs(env)
    assert env.observation_spec["pixels"].dtype == torch.uint8
    assert env.observation_spec["pixels"].shape == (32, 32, 3)
    assert env.action_spec.shape == (7,)
    assert env.full_reward_spec["reward"].shape == (1,)
    from sitcom_gym.envs.base import ACTION_HIGH

    np.testing.assert_allclose(env.action_spec.space.high.numpy(), ACTION_HIGH)


def test_reset_from_observation_and_batched_rollout(tiny_model, frames):
    env = WorldModelEnv(tiny_model, reward_fn=lambda p, s, a: s[:, 0] * 0 + 2.0)
    counting = CountingModel(tiny_model)
    env.model = counting
    td = env.reset_from_observation(_obs(frames), 5)
    assert td.batch_size == (5,)
    assert (td["pixels"] == torch.from_numpy(frames[0])).all()
    actions = torch.linspace(-0.05, 0.05, 5)[:, None].expand(5, 7).clone()

    from tensordict.nn import TensorDictModule

    policy = TensorDictModule(lambda state: actions, in_keys=["state"], out_keys=["action"])

    rollout = env.rollout(4, policy=policy, tensordict=td, auto_reset=False)
    assert rollout.batch_size == (5, 4)
    assert rollout["next", "pixels"].dtype == torch.uint8
    assert rollout["next", "reward"].shape == (5, 4, 1)
    assert torch.all(rollout["next", "reward"] == 2.0)
    assert counting.batches == [5, 5, 5, 5]  # one forward pass per step for all candidates
    # different actions give different imagined states; step 2 continues from step 1's prediction
    assert not torch.allclose(rollout["next", "state"][0, -1], rollout["next", "state"][-1, -1])
    assert torch.equal(rollout["pixels"][:, 1], rollout["next", "pixels"][:, 0])


def test_zero_reward_without_reward_fn(tiny_model, frames):
    env = WorldModelEnv(tiny_model)
    td = env.reset_from_observation(_obs(frames), 2).set("action", torch.zeros(2, 7))
    out = env.step(td)
    assert torch.equal(out["next", "reward"], torch.zeros(2, 1))


def test_bad_inputs(tiny_model, frames):
    env = WorldModelEnv(tiny_model)
    with pytest.raises(ValueError, match=r"\(B, 32, 32, 3\)"):
        env.reset_from_observation({"image": np.zeros((64, 64, 3), np.uint8), "state": np.zeros(7)}, 2)
    with pytest.raises(TypeError, match="uint8"):
        env.reset_from_observation({"image": frames[0].astype(np.float32), "state": np.zeros(7)}, 2)
    with pytest.raises(ValueError, match="n must be"):
        env.reset_from_observation(_obs(frames), 0)
    td = env.reset_from_observation(_obs(frames), 3)
    with pytest.raises(ValueError, match="does not match the env's batch"):
        env._step(TensorDict({"pixels": td["pixels"], "state": td["state"], "action": torch.zeros(2, 7)},
                             batch_size=[]))
    with pytest.raises(ValueError, match="Action bounds"):
        WorldModelEnv(tiny_model, action_low=np.zeros(6), action_high=np.ones(6))


def test_history_starts_from_the_observations_previous_step_and_follows_the_rollout(conv_model, frames):
    from sitcom_gym.world_model.dynamics import DynamicsModel

    model = DynamicsModel.from_checkpoint(conv_model.checkpoint_state(), add_history=True)
    with torch.no_grad():
        torch.nn.init.normal_(model.history_in.weight, std=0.5)
    env = WorldModelEnv(model)
    fresh = env.reset_from_observation(_obs(frames), 2)
    assert torch.equal(fresh["history"], torch.zeros(2, HISTORY_DIM))  # no previous step: an episode's start
    obs = {**_obs(frames), "previous_action": np.full(7, 0.02, np.float32), "previous_state": np.zeros(7, np.float32)}
    td = env.reset_from_observation(obs, 2)
    expected = torch.cat([torch.full((7,), 0.02), torch.from_numpy(obs["state"]), torch.zeros(3)])
    torch.testing.assert_close(td["history"], expected.expand(2, HISTORY_DIM))
    action = torch.full((2, 7), 0.01)
    out = env.step(td.set("action", action))["next"]
    # the target (at the end effector here: the observation names none) moves with the action
    moved_target = advance_target(td["state"][:, :3], action) - out["state"][:, :3]
    torch.testing.assert_close(out["history"], torch.cat([action, out["state"] - td["state"], moved_target], 1))
    aimed = env.reset_from_observation({**obs, "controller_target": obs["state"][:3] + 0.02}, 2)
    torch.testing.assert_close(aimed["history"][:, 14:], torch.full((2, 3), 0.02))
    # the model reads it: the same start without the previous step imagines another state
    other = env.step(fresh.set("action", action))["next"]
    assert not torch.allclose(other["state"], out["state"])
    with pytest.raises(ValueError, match="it has only 'previous_state'"):
        env.reset_from_observation({**_obs(frames), "previous_state": np.zeros(7)}, 2)
    with pytest.raises(ValueError, match=r"history must be \(2, 17\) finite numbers, got shape \(2, 7\)"):
        env._step(td.clone().set("history", torch.zeros(2, 7)).set("action", action))
    with pytest.raises(ValueError, match="with NaN or inf"):
        env._step(td.clone().set("history", torch.full((2, HISTORY_DIM), float("nan"))).set("action", action))


def test_bf16_precision_is_opt_in_and_steps_near_fp32(conv_model, frames):
    with pytest.raises(ValueError, match="Unknown precision 'fp16'"):
        WorldModelEnv(conv_model, precision="fp16")
    outputs = {}
    for precision in ("fp32", "bf16"):
        env = WorldModelEnv(conv_model, precision=precision)
        td = env.reset_from_observation(_obs(frames), 3).set("action", torch.full((3, 7), 0.02))
        outputs[precision] = env.step(td)["next"]
    fp32, bf16 = outputs["fp32"], outputs["bf16"]
    assert bf16["pixels"].dtype == torch.uint8 and bf16["state"].dtype == bf16["history"].dtype == torch.float32
    assert not torch.equal(bf16["pixels"], fp32["pixels"])  # autocast ran: bfloat16 rounds differently
    assert (bf16["pixels"].int() - fp32["pixels"].int()).abs().float().mean() < 2  # but stays near float32
    torch.testing.assert_close(bf16["state"], fp32["state"], atol=0.02, rtol=0.05)
