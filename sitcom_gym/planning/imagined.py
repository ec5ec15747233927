"""Planning in imagination: candidates rolled out in the learned ``WorldModelEnv``.

:class:`WorldModelPlanner` is Algorithm 1 with ``f_dyn`` the learned dynamics model: all
``n`` candidates advance together, so one rollout step is one batched forward pass of
the dynamics model and one batched policy call (``horizon`` of each, never
``n x horizon``). Final imagined states are scored by oracle replay in the simulator
(how the SITCOM paper reports its numbers) or by the learned reward model (no simulator).

:class:`TorchRLPlanner` runs torchrl's ``CEMPlanner`` or ``MPPIPlanner`` on the same
``WorldModelEnv`` (sampling-based trajectory optimisation without the policy), scored by
the learned reward model, for a fair comparison to policy-guided sampling.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from sitcom_gym.policies.protocol import check_actions

from .base import PlanResult, Rollouts, check_first_actions, check_horizon
from .rewards import LearnedReward, make_reward


def load_world_model(world_model=None):
    """A dynamics model from ``None`` (shipped ``"finetuned"``), ``"base"``/``"finetuned"``, a path or a model."""
    from sitcom_gym.world_model.dynamics import DynamicsModel, load_packaged

    if world_model is None:
        return load_packaged("finetuned")
    if isinstance(world_model, DynamicsModel):
        return world_model.eval()
    if isinstance(world_model, str) and world_model in ("base", "finetuned"):
        return load_packaged(world_model)
    return DynamicsModel.from_checkpoint(world_model)


def make_world_model_env(env, world_model=None, reward_fn=None):
    """A ``WorldModelEnv`` for a real env; ``world_model`` may already be a ``WorldModelEnv``.

    Raises:
        ValueError: the model's frame size differs from the env's images.
    """
    from sitcom_gym.world_model.env import WorldModelEnv

    if isinstance(world_model, WorldModelEnv):
        size = tuple(env.observation_space["image"].shape)
        expected = (world_model.model.image_size, world_model.model.image_size, 3)
        if size != expected:
            raise ValueError(f"The env renders {size} frames but the world model takes {expected}.")
        return world_model
    return WorldModelEnv.from_gym_env(load_world_model(world_model), env, reward_fn=reward_fn)


def _check_reward_frames(reward, env) -> None:
    size = getattr(reward, "image_size", None)
    if size is not None and tuple(env.observation_space["image"].shape) != (size, size, 3):
        raise ValueError(f"The reward model takes {size}x{size} frames but the env renders "
                         f"{tuple(env.observation_space['image'].shape)}.")


def _sim_state_or_none(env):
    getter = getattr(env, "get_sim_state", None)
    return getter() if callable(getter) else None


class WorldModelPlanner:
    """Policy-guided candidates rolled out together in a ``WorldModelEnv``.

    Args:
        world_model_env: the ``WorldModelEnv`` (built with ``batch_size=[]``; the ``n``
            candidates are the batch of the tensordict).
        reward: ``"oracle"`` (replay in the simulator, default), ``"learned"`` or a reward object.
    """

    imagined = True  # the policy acts on imagined frames: the wrapper refuses policies that read the simulator

    def __init__(self, world_model_env, reward="oracle"):
        self.world_model_env = world_model_env
        self.reward = make_reward(reward)

    @classmethod
    def for_env(cls, env, world_model=None, reward="oracle") -> "WorldModelPlanner":
        """Builds the planner for a real env, checking frame sizes of world and reward model."""
        reward = make_reward(reward)
        _check_reward_frames(reward, env)
        return cls(make_world_model_env(env, world_model), reward)

    def plan(self, real_env, obs: dict, first_actions: np.ndarray, policy, horizon: int,
             return_rollouts: bool = False) -> PlanResult:
        """Imagines every candidate ``horizon`` steps; the real env is only read (oracle replay restores it)."""
        first_actions = check_first_actions(first_actions)
        horizon = check_horizon(horizon)
        n, dim = first_actions.shape
        wm = self.world_model_env
        # Only a reward that replays in the simulator (the oracle) sees the real env; with any
        # other reward planning makes no simulator call at all.
        replays = getattr(self.reward, "needs_real_env", False)
        env = getattr(real_env, "unwrapped", real_env) if replays else None
        start = _sim_state_or_none(env) if replays else None
        instruction = str(obs["instruction"])
        t0 = time.perf_counter()
        policy_time = 0.0

        td = wm.reset_from_observation(obs, n)
        actions = np.zeros((n, horizon, dim), np.float32)
        frames = [np.repeat(np.asarray(obs["image"])[None], n, 0)] if return_rollouts else None
        step_actions = first_actions
        for t in range(horizon):
            actions[:, t] = step_actions
            td.set("action", torch.from_numpy(step_actions))
            td = wm.step(td).get("next")  # one batched dynamics pass for all n candidates
            batch = {"image": td.get("pixels").numpy(), "instruction": [instruction] * n,
                     "state": td.get("state").numpy()}
            if frames is not None:
                frames.append(batch["image"])
            if t + 1 < horizon:
                p0 = time.perf_counter()
                greedy = policy.sample(batch, temperature=0.0)
                policy_time += time.perf_counter() - p0
                step_actions = check_actions(greedy, (n, dim), type(policy).__name__)
        imagine_time = time.perf_counter() - t0

        stacked = np.stack(frames, 1) if frames is not None else None
        rollouts = Rollouts(initial_obs=obs, actions=actions, final_obs=batch, final_infos=None,
                            real_env=env, start_state=start, frames=stacked)
        t1 = time.perf_counter()
        scores = np.asarray(self.reward.score(rollouts), dtype=np.float64)
        info = {"imagine_time": imagine_time, "policy_time": policy_time, "score_time": time.perf_counter() - t1,
                "final_states": batch["state"]}
        return PlanResult(actions=actions, scores=scores, frames=stacked, info=info)


class _ReturnToGo(torch.nn.Module):
    """MPPI 'advantage': the sum of imagined rewards from each step on (no value function)."""

    def forward(self, tensordict):
        reward = tensordict.get(("next", "reward"))  # (..., T, 1)
        tensordict.set("advantage", reward.flip(-2).cumsum(-2).flip(-2))
        return tensordict


class TorchRLPlanner:
    """torchrl's ``CEMPlanner`` / ``MPPIPlanner`` on a ``WorldModelEnv`` (no policy guidance).

    The policy and the first actions are not used; the plan is one action (torchrl's
    planners return the first action of the optimised mean), so the wrapper executes
    one step and replans. They optimise in the normalised action space ``[-1, 1]``
    (torchrl's ``ActionScaling``): their sampler starts at mean 0, std 1, which in raw
    units (translations of at most 0.05 m) would clip nearly every first sample to a
    corner of the action box. The env's reward (``reward_fn``) is summed over the horizon;
    :meth:`for_env` scores imagined frames with the learned reward model. ``scores`` is
    NaN: these planners do not expose candidate scores.

    Args:
        world_model_env: a ``WorldModelEnv`` with a ``reward_fn``.
        method: ``"cem"`` or ``"mppi"``.
        optim_steps, num_candidates, top_k: the planners' sampling budget.
        temperature: MPPI's temperature.
    """

    needs_first_actions = False

    def __init__(self, world_model_env, method: str = "cem", optim_steps: int = 3, num_candidates: int = 32,
                 top_k: int = 4, temperature: float = 1.0):
        from torchrl.envs import TransformedEnv
        from torchrl.envs.transforms import ActionScaling
        from torchrl.modules import CEMPlanner, MPPIPlanner

        if method not in ("cem", "mppi"):
            raise ValueError(f"method must be 'cem' or 'mppi', got {method!r}.")
        if not (1 <= top_k <= num_candidates) or optim_steps < 1:
            raise ValueError(f"Need 1 <= top_k <= num_candidates and optim_steps >= 1, got top_k={top_k}, "
                             f"num_candidates={num_candidates}, optim_steps={optim_steps}.")
        if world_model_env.reward_fn is None:
            raise ValueError("TorchRLPlanner needs a WorldModelEnv with a reward_fn (its reward is all zeros).")
        self.world_model_env, self.method = world_model_env, method
        spec = world_model_env.action_spec.space
        self._loc, self._scale = (spec.high + spec.low) / 2, (spec.high - spec.low) / 2
        normalised = TransformedEnv(world_model_env, ActionScaling())
        common = dict(planning_horizon=1, optim_steps=optim_steps, num_candidates=num_candidates, top_k=top_k)
        if method == "cem":
            self.planner = CEMPlanner(normalised, **common)
        else:
            self.planner = MPPIPlanner(normalised, _ReturnToGo(), temperature=temperature, **common)

    @classmethod
    def for_env(cls, env, world_model=None, method: str = "cem", reward_checkpoint=None, **kwargs):
        """CEM/MPPI for a real env with the learned reward model on imagined frames."""
        learned = LearnedReward(reward_checkpoint)
        _check_reward_frames(learned, env)
        planner = None

        def reward_fn(pixels, state, action):
            return torch.from_numpy(learned.model.predict(pixels.numpy(), planner._instruction)).float()

        planner = cls(make_world_model_env(env, world_model, reward_fn=reward_fn), method=method, **kwargs)
        return planner

    def plan(self, real_env, obs: dict, first_actions, policy, horizon: int,
             return_rollouts: bool = False) -> PlanResult:
        self.planner.planning_horizon = check_horizon(horizon)
        self._instruction = str(obs["instruction"])
        t0 = time.perf_counter()
        td = self.world_model_env.reset_from_observation(obs, 1)
        with torch.no_grad():
            action = (self.planner.planning(td).reshape(1, 1, -1) * self._scale + self._loc).numpy().astype(np.float32)
        return PlanResult(actions=action, scores=np.array([np.nan]), frames=None,
                          info={"method": self.method, "optimise_time": time.perf_counter() - t0})
