"""``WorldModelEnv``: the learned dynamics model as a TorchRL environment.

A thin :class:`torchrl.envs.EnvBase` around a :class:`DynamicsModel`:

* keys: ``"pixels"`` (H, W, 3) uint8, ``"state"`` (7,) float32, ``"history"`` (17,) float32
  (the previous action, the state change it caused and the controller target's offset from the
  end effector, moved by each action; zeros at an episode's start; read by a model with
  ``ConvFiLMConfig.history``), ``"action"`` (7,) bounded as the real task env's action
  space, ``("next", "reward")`` (..., 1), and ``"instruction"`` (non-tensor string) carried
  along unchanged;
* the env is built with ``batch_size=[]`` (specs without batch dims) and is fed
  tensordicts of any leading shape ``[B]`` or ``[B, C]``. TorchRL's ``CEMPlanner``
  expands the tensordict to ``[B, candidates]``, which fails on an env whose
  ``batch_size`` is non-empty, so the batch lives in the data, not the env;
* :meth:`reset_from_observation` starts ``n`` entries from one real observation
  (SITCOM's n candidates), with the real previous step when the observation carries it;
* every step of every entry runs as **one** batched forward pass of the model, on the device
  the model is on (tensordicts stay on the CPU); ``precision="bf16"`` runs it under bfloat16
  autocast (opt-in: faster on hardware with bfloat16 units, not bitwise the float32 step);
* reward: zeros, or ``reward_fn(pixels, state, action) -> (N,)`` / ``(N, 1)`` — a task
  or learned reward (the SITCOM planner may instead score final states itself).
  The world model never ends an episode (done/terminated are always False).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Composite, NonTensor, Unbounded
from torchrl.envs import EnvBase

from sitcom_gym.catalog import ACTION_DIM, HISTORY_DIM, STATE_DIM
from sitcom_gym.devices import autocast, check_precision_name, resolve_device
from sitcom_gym.world_model.dynamics import DynamicsModel
from sitcom_gym.world_model.history import observation_history, previous_step

RewardFn = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]


class WorldModelEnv(EnvBase):
    """TorchRL env whose transitions are imagined by a learned dynamics model.

    Args:
        model: the dynamics model (put in eval mode; gradients are not tracked).
        action_low, action_high: action bounds (7,), e.g. the real env's
            ``action_space.low/high``; defaults to ``sitcom_gym.envs.base`` bounds.
        reward_fn: optional reward on the *next* state; ``None`` gives zero reward.
        instruction: default language instruction carried in the tensordict.
        precision: ``"fp32"`` (default) or ``"bf16"``: the model steps under bfloat16 autocast
            (``sitcom_gym.devices.autocast``); its outputs are float32 again.
        device: a device name (``"cpu"``, ``"cuda"``, ``"cuda:N"``, ``"mps"``, ``"auto"``) to move
            the model to; ``None`` (default) leaves it where it is. Tensordicts stay on the CPU.

    Raises:
        ValueError: action bounds of the wrong shape, an unknown precision, or a device this
            machine does not have (the message names it and the available ones).
    """

    def __new__(cls, *args, **kwargs):
        # Not batch-locked (as torchrl's ModelBasedEnvBase): tensordicts of any batch shape step.
        return super().__new__(cls, *args, _inplace_update=False, _batch_locked=False, **kwargs)

    def __init__(self, model: DynamicsModel, action_low=None, action_high=None,
                 reward_fn: RewardFn | None = None, instruction: str = "", precision: str = "fp32",
                 device: str | None = None):
        check_precision_name(precision)
        super().__init__(device="cpu", batch_size=torch.Size([]))
        self.model = model.eval() if device is None else model.eval().to(resolve_device(device))
        self.precision = precision
        self.reward_fn = reward_fn
        self.instruction = instruction
        if action_low is None or action_high is None:
            from sitcom_gym.envs.base import ACTION_HIGH, ACTION_LOW

            action_low, action_high = ACTION_LOW, ACTION_HIGH
        low = torch.as_tensor(np.asarray(action_low, np.float32))
        high = torch.as_tensor(np.asarray(action_high, np.float32))
        if low.shape != (ACTION_DIM,) or high.shape != (ACTION_DIM,):
            raise ValueError(f"Action bounds must have shape ({ACTION_DIM},), got {tuple(low.shape)}, {tuple(high.shape)}.")
        s = model.image_size
        self.observation_spec = Composite(
            pixels=Bounded(0, 255, (s, s, 3), dtype=torch.uint8),
            state=Unbounded((STATE_DIM,), dtype=torch.float32),
            history=Unbounded((HISTORY_DIM,), dtype=torch.float32),
            instruction=NonTensor(shape=(), example_data=""),
        )
        self.action_spec = Bounded(low, high, (ACTION_DIM,), dtype=torch.float32)
        self.reward_spec = Unbounded((1,), dtype=torch.float32)

    @classmethod
    def from_gym_env(cls, model: DynamicsModel, env, reward_fn: RewardFn | None = None,
                     device: str | None = None, precision: str = "fp32") -> "WorldModelEnv":
        """Copies the action bounds of a real (gymnasium) task env and checks its frame size
        (``reward_fn``, ``device`` and ``precision`` as in the constructor)."""
        space = env.action_space
        img_shape = env.observation_space["image"].shape
        if tuple(img_shape) != (model.image_size, model.image_size, 3):
            raise ValueError(f"The env renders {img_shape} frames but the model takes "
                             f"({model.image_size}, {model.image_size}, 3).")
        return cls(model, space.low, space.high, reward_fn, precision=precision, device=device)

    # ------------------------------------------------------------------ public helpers
    def reset_from_observation(self, obs: dict, n: int) -> TensorDictBase:
        """Resets ``n`` entries to one real observation (dict with ``image``, ``state``, ``instruction``).

        An observation that also carries the real env's previous step, ``previous_action`` and
        ``previous_state`` (``catalog.PREVIOUS_ACTION_KEY``/``PREVIOUS_STATE_KEY``, as the world-model
        planning backend adds them from the robot's report, ``planning.imagined.robot_start``), starts the entries' ``history`` from it; without them it is zeros, as
        at an episode's first step. So does its ``controller_target`` for the target's offset.

        Returns:
            A tensordict of batch size ``[n]`` to pass to ``rollout(..., tensordict=td,
            auto_reset=False)`` or to a torchrl planner.
        """
        if n < 1:
            raise ValueError(f"n must be >= 1, got {n}.")
        missing = [k for k in ("image", "state") if not isinstance(obs, dict) or k not in obs]
        if missing:
            raise ValueError(f"An observation needs 'image' and 'state' entries; missing {missing}.")
        image = torch.as_tensor(np.asarray(obs["image"]))
        state = torch.as_tensor(np.asarray(obs["state"], np.float32))
        if state.shape != (STATE_DIM,) or not torch.isfinite(state).all():
            raise ValueError(f"The observation's state must be {STATE_DIM} finite numbers, got {state.tolist()}.")
        self._check_frames(image.unsqueeze(0))
        history = observation_history(obs)
        td = TensorDict({"pixels": image.expand(n, *image.shape).clone(),
                         "state": state.expand(n, *state.shape).clone(),
                         "history": history.expand(n, HISTORY_DIM).clone()}, batch_size=[n])
        td.set_non_tensor("instruction", str(obs.get("instruction", self.instruction)))
        # EnvBase.reset insists on tensordict.batch_size == env.batch_size ([]); the batch lives
        # in the data here, so the reset tensordict is built directly (rollout accepts it).
        return self._reset(td)

    # ------------------------------------------------------------------ EnvBase
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        batch = tensordict.batch_size if tensordict is not None else torch.Size([])
        s = self.model.image_size
        if tensordict is not None and "pixels" in tensordict.keys():
            pixels = tensordict.get("pixels")
            self._check_frames(pixels.reshape(-1, *pixels.shape[len(batch):]))
            state = tensordict.get("state") if "state" in tensordict.keys() else \
                self.model.state_mean.cpu().expand(*batch, STATE_DIM).clone()
        else:  # no start frame given: a blank frame at the mean proprio state
            pixels = torch.zeros(*batch, s, s, 3, dtype=torch.uint8)
            state = self.model.state_mean.cpu().expand(*batch, STATE_DIM).clone()
        history = torch.zeros(*batch, HISTORY_DIM)
        if tensordict is not None and "history" in tensordict.keys():
            history = tensordict.get("history").to(torch.float32)
        instruction = self.instruction
        if tensordict is not None and "instruction" in tensordict.keys():
            instruction = tensordict.get("instruction")
        out = TensorDict({"pixels": pixels.clone(), "state": state.to(torch.float32).clone(),
                          "history": history.clone(), "done": torch.zeros(*batch, 1, dtype=torch.bool),
                          "terminated": torch.zeros(*batch, 1, dtype=torch.bool)}, batch_size=batch)
        out.set_non_tensor("instruction", instruction)
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        batch = tensordict.batch_size
        pixels, state, action = tensordict.get("pixels"), tensordict.get("state"), tensordict.get("action")
        lead = pixels.shape[:-3]
        if action.shape != (*lead, ACTION_DIM):
            raise ValueError(f"Action batch {tuple(action.shape)} does not match the env's batch "
                             f"{tuple(lead)} (expected {(*lead, ACTION_DIM)}).")
        if not torch.isfinite(action).all():  # the real env rejects these too; the model would spread NaN
            raise ValueError(f"Actions contain NaN or inf: {action.reshape(-1, ACTION_DIM).tolist()}.")
        device = self.model.state_mean.device  # the model's; frames cross to it as uint8
        frames = self._check_frames(pixels.reshape(-1, *pixels.shape[-3:]).to(device))
        flat_state, flat_action = state.reshape(-1, STATE_DIM).float(), action.reshape(-1, ACTION_DIM).float()
        history = self._checked_history(tensordict, lead)
        model_history = None if history is None else history.to(device)
        with torch.no_grad():  # one batched forward pass for all entries
            with autocast(device, self.precision):  # fp32: no autocast at all
                next_frames, next_state = self.model.step(frames, flat_state.to(device), flat_action.to(device),
                                                          model_history)
            next_pixels = next_frames.float().mul(255).round().to(torch.uint8).permute(0, 2, 3, 1).cpu()
            next_state = next_state.float().cpu()
            if self.reward_fn is None:
                reward = torch.zeros(next_pixels.shape[0], 1)
            else:
                reward = torch.as_tensor(self.reward_fn(next_pixels, next_state, action.reshape(-1, ACTION_DIM)),
                                         dtype=torch.float32).reshape(-1, 1)
        out = TensorDict({
            "pixels": next_pixels.reshape(pixels.shape),
            "state": next_state.reshape(*lead, STATE_DIM),
            "history": previous_step(flat_action, flat_state, next_state, history).reshape(*lead, HISTORY_DIM),
            "reward": reward.reshape(*lead, 1),
            "done": torch.zeros(*lead, 1, dtype=torch.bool),
            "terminated": torch.zeros(*lead, 1, dtype=torch.bool),
        }, batch_size=batch)
        if "instruction" in tensordict.keys():
            out.set_non_tensor("instruction", tensordict.get("instruction"))
        return out

    @staticmethod
    def _checked_history(tensordict: TensorDictBase, lead) -> torch.Tensor | None:
        """The tensordict's ``history`` flattened to (N, 17), or ``None`` (a zero history) without one."""
        if "history" not in tensordict.keys():
            return None
        history = tensordict.get("history")
        if history.shape != (*lead, HISTORY_DIM) or not torch.isfinite(history).all():
            raise ValueError(f"history must be {(*lead, HISTORY_DIM)} finite numbers, got shape {tuple(history.shape)}"
                             f"{'' if history.shape != (*lead, HISTORY_DIM) else ' with NaN or inf'}.")
        return history.reshape(-1, HISTORY_DIM).float()

    def _set_seed(self, seed: int | None) -> None:
        return None  # the model is deterministic: nothing to seed

    def _check_frames(self, pixels: torch.Tensor) -> torch.Tensor:
        """(N, H, W, 3) uint8 -> float (N, 3, H, W), rejecting wrong sizes and dtypes."""
        return self.model.frames_to_tensor(pixels)
