"""The world-model backend: candidates rolled out in the learned ``WorldModelEnv``.

:class:`WorldModelBackend` imagines ``n`` copies of the real state with the learned dynamics
model. It reads from the real env only what a real robot has: the observation and the
controller's report (``robot_feedback()``: the last action, the proprio state it was taken in
and the controller's target), which a world model that reads history starts from. Planners
on it run with the real env sealed (:func:`~sitcom_gym.planning.base.planning_seal`).
SITCOM-World-Model is Algorithm 1 on it
(:class:`~sitcom_gym.planning.factory.WorldModelPlanner`); CEM/MPPI (:mod:`.trajopt`) plan on
it too. Imagined plans are scored by oracle replay in the simulator (how the SITCOM paper
reports its numbers) or by a learned reward (no simulator).
"""

from __future__ import annotations

import numpy as np
import torch

from sitcom_gym.catalog import CONTROLLER_TARGET_KEY, PREVIOUS_ACTION_KEY, PREVIOUS_STATE_KEY

from .base import BatchStep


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


def make_world_model_env(env, world_model=None, reward_fn=None, device=None):
    """A ``WorldModelEnv`` for a real env; ``world_model`` may already be a ``WorldModelEnv``.

    Args:
        env: the real env (its action bounds and frame size).
        world_model: see :func:`load_world_model`, or a ``WorldModelEnv``.
        reward_fn: the per-step reward of a new ``WorldModelEnv``.
        device: a device name to move the dynamics model to (``None``: leave it where it is).

    Raises:
        ValueError: the model's frame size differs from the env's images, or the device is not
            on this machine.
    """
    from sitcom_gym.world_model.env import WorldModelEnv

    if isinstance(world_model, WorldModelEnv):
        size = tuple(env.observation_space["image"].shape)
        expected = (world_model.model.image_size, world_model.model.image_size, 3)
        if size != expected:
            raise ValueError(f"The env renders {size} frames but the world model takes {expected}.")
        if device is not None:
            from sitcom_gym.devices import resolve_device

            world_model.model.to(resolve_device(device))
        return world_model
    return WorldModelEnv.from_gym_env(load_world_model(world_model), env, reward_fn=reward_fn, device=device)


def check_reward_frames(reward, env) -> None:
    size = getattr(reward, "image_size", None)
    if size is not None and tuple(env.observation_space["image"].shape) != (size, size, 3):
        raise ValueError(f"The reward model takes {size}x{size} frames but the env renders "
                         f"{tuple(env.observation_space['image'].shape)}.")


def robot_start(real_env, obs):
    """``obs`` with what the real robot's controller reports (``robot_feedback()``), under the keys a
    ``WorldModelEnv`` starts its history from: the controller's target (``catalog.CONTROLLER_TARGET_KEY``)
    and, after the episode's first step, the last action and the proprio state it was taken in
    (``PREVIOUS_ACTION_KEY``/``PREVIOUS_STATE_KEY``). ``obs`` itself when it is not a dict or the env
    reports nothing (then the world model starts as at an episode's first step)."""
    report = getattr(getattr(real_env, "unwrapped", real_env), "robot_feedback", None)
    if not isinstance(obs, dict) or not callable(report):
        return obs
    feedback = report()
    start = {**obs, CONTROLLER_TARGET_KEY: feedback.target_position}
    if feedback.last_action is not None:
        start[PREVIOUS_ACTION_KEY], start[PREVIOUS_STATE_KEY] = feedback.last_action, feedback.last_action_state
    return start


class WorldModelBackend:
    """``n`` imagined copies of the real state in a ``WorldModelEnv`` (a rollout backend).

    All copies advance together: one step is one batched forward pass of the dynamics model.
    The real env is never touched: ``start`` reads the observation and ``robot_feedback()``
    (:func:`robot_start`), and planners seal the real env while they imagine. The world model
    never ends an episode.

    Args:
        world_model_env: the ``WorldModelEnv`` (built with ``batch_size=[]``; the copies are
            the batch of the tensordict). Its ``reward_fn``, if any, gives the per-step rewards.
    """

    imagined = True  # a policy acting here sees imagined frames: it must not read the simulator

    def __init__(self, world_model_env):
        self.world_model_env = world_model_env

    def start(self, real_env, obs: dict, n: int, observe: bool = True) -> None:
        """Starts ``n`` imagined copies of ``obs`` and the robot's report (imagination is frames:
        ``observe`` changes nothing)."""
        self._instruction = [str(obs["instruction"])] * n
        self._td = self.world_model_env.reset_from_observation(robot_start(real_env, obs), n)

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

    def idle_actions(self, actions: np.ndarray) -> np.ndarray:
        return np.zeros_like(actions)  # never used: imagined episodes do not end
