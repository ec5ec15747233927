"""Planning in imagination: candidates rolled out in the learned ``WorldModelEnv``.

:class:`WorldModelBackend` is the rollout backend over the learned dynamics model and
:class:`WorldModelPlanner` is Algorithm 1 (:mod:`.policy_guided`) on it. Final imagined
states are scored by oracle replay in the simulator (how the SITCOM paper reports its
numbers) or by the learned reward model (no simulator). CEM/MPPI (:mod:`.trajopt`) plan on
the same backend.
"""

from __future__ import annotations

import numpy as np
import torch

from .base import BatchStep
from .policy_guided import PolicyGuidedPlanner
from .rewards import make_reward


def load_world_model(world_model=None):
    """A dynamics model from ``None`` (shipped ``"finetuned"``), ``"base"``/``"finetuned"``, a path or a model."""
    from sitcom_gym.catalog import SHIPPED_WORLD_MODELS
    from sitcom_gym.world_model.dynamics import DynamicsModel, load_packaged

    if world_model is None:
        return load_packaged("finetuned")
    if isinstance(world_model, DynamicsModel):
        return world_model.eval()
    if isinstance(world_model, str) and world_model in SHIPPED_WORLD_MODELS:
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


def check_reward_frames(reward, env) -> None:
    size = getattr(reward, "image_size", None)
    if size is not None and tuple(env.observation_space["image"].shape) != (size, size, 3):
        raise ValueError(f"The reward model takes {size}x{size} frames but the env renders "
                         f"{tuple(env.observation_space['image'].shape)}.")


class WorldModelBackend:
    """``n`` imagined copies of the real state in a ``WorldModelEnv`` (a rollout backend).

    All copies advance together: one step is one batched forward pass of the dynamics model.
    The real env is not touched: only a reward that replays in the simulator (the oracle) is
    handed it and its snapshot (:meth:`rollout_context`). The world model never ends an episode.

    Args:
        world_model_env: the ``WorldModelEnv`` (built with ``batch_size=[]``; the copies are
            the batch of the tensordict). Its ``reward_fn``, if any, gives the per-step rewards.
    """

    imagined = True  # a policy acting here sees imagined frames: it must not read the simulator

    def __init__(self, world_model_env):
        self.world_model_env = world_model_env

    def start(self, real_env, obs: dict, n: int, observe: bool = True) -> None:
        """Starts ``n`` imagined copies of ``obs`` (imagination is frames: ``observe`` changes nothing)."""
        self._real_env = real_env  # not read here: only rollout_context (for the oracle) touches it
        self._instruction = [str(obs["instruction"])] * n
        self._td = self.world_model_env.reset_from_observation(obs, n)

    def step(self, actions: np.ndarray) -> BatchStep:
        td = self._td
        td.set("action", torch.from_numpy(np.ascontiguousarray(actions, np.float32)))
        td = self._td = self.world_model_env.step(td).get("next")  # one batched pass for all copies
        batch = {"image": td.get("pixels").numpy(), "instruction": self._instruction,
                 "state": td.get("state").numpy()}
        rewards = None
        if self.world_model_env.reward_fn is not None:
            rewards = td.get("reward").reshape(-1).numpy().astype(np.float64)
        return BatchStep(batch, rewards, np.zeros(len(actions), bool), None)

    def stop(self) -> None:
        """Nothing to restore: imagination never touches the real env."""

    def rollout_context(self) -> dict:
        # Imagination leaves the real env untouched, so its state now is its state at start.
        env = getattr(self._real_env, "unwrapped", self._real_env)
        getter = getattr(env, "get_sim_state", None)
        start = getter() if callable(getter) else None
        return {"real_env": env if start is not None else None, "start_state": start}

    def idle_actions(self, actions: np.ndarray) -> np.ndarray:
        return np.zeros_like(actions)  # never used: imagined episodes do not end


class WorldModelPlanner(PolicyGuidedPlanner):
    """SITCOM-World-Model: Algorithm 1 with rollouts imagined in a ``WorldModelEnv``.

    One rollout step is one batched forward pass of the dynamics model and one batched
    policy call (``horizon`` of each, never ``n x horizon``).

    Args:
        world_model_env: the ``WorldModelEnv``.
        reward: ``"oracle"`` (replay in the simulator, default), ``"learned"`` or a reward object.
        rollout_temperature: the policy's sampling temperature after each rollout's first
            action (0, default: greedy, Algorithm 1).
    """

    def __init__(self, world_model_env, reward="oracle", rollout_temperature: float = 0.0):
        super().__init__(WorldModelBackend(world_model_env), reward, rollout_temperature)

    @property
    def world_model_env(self):
        return self.backend.world_model_env

    @classmethod
    def for_env(cls, env, world_model=None, reward="oracle", rollout_temperature: float = 0.0) -> "WorldModelPlanner":
        """Builds the planner for a real env, checking frame sizes of world and reward model."""
        reward = make_reward(reward)
        check_reward_frames(reward, env)
        return cls(make_world_model_env(env, world_model), reward, rollout_temperature)
