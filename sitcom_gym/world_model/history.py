"""The WidowX controller's history, the input a world model with ``ConvFiLMConfig.history`` reads.

The task env's controller tracks a commanded pose that the proprio state does not hold, so how far
the arm moves next depends on the steps before. The history of a step, ``(B, 17)``
(``catalog.HISTORY_DIM``), is the previous action, the proprio-state change it caused (zeros at an
episode's first step) and the controller target's offset from the end effector. Along an unroll all
three are the model's own; at a plan's root they come from the real env's last step.
"""

from __future__ import annotations

import numpy as np
import torch

from sitcom_gym.catalog import (ACTION_DIM, CONTROLLER_TARGET_KEY, HISTORY_DIM, MAX_TRANSLATION, PREVIOUS_ACTION_KEY,
                                PREVIOUS_STATE_KEY, PREVIOUS_STEP_DIM, STATE_DIM, TARGET_OFFSET_DIM, WORKSPACE_HIGH,
                                WORKSPACE_LOW)


def advance_target(target, action) -> torch.Tensor:
    """The task env's controller target after ``action``, ``(..., 3)``: its translation clipped to
    +-``MAX_TRANSLATION``, added, and the sum clipped to the workspace (``envs.base.WidowXEnv.step``)."""
    target = torch.as_tensor(target, dtype=torch.float32)
    step = torch.as_tensor(action, dtype=torch.float32)[..., :TARGET_OFFSET_DIM].clamp(-MAX_TRANSLATION, MAX_TRANSLATION)
    low, high = (torch.tensor(b, dtype=torch.float32, device=target.device) for b in (WORKSPACE_LOW, WORKSPACE_HIGH))
    return torch.clamp(target + step, low, high)


def controller_targets(first_state, actions) -> np.ndarray:
    """The controller's target position through an episode recorded from reset, ``(T + 1, 3)`` float32:
    the end effector's position at reset, then :func:`advance_target` after each of the ``(T, 7)`` actions."""
    targets = [torch.as_tensor(np.asarray(first_state[:3], np.float32))]
    for action in torch.as_tensor(np.asarray(actions, np.float32)):
        targets.append(advance_target(targets[-1], action))
    return torch.stack(targets).numpy()


def previous_step(previous_action, previous_state, state, previous_history=None) -> torch.Tensor:
    """The history input of a step, ``(B, 17)``: the previous action, the state change it caused, and
    the controller target's offset from the end effector now.

    Args:
        previous_action: ``(B, 7)`` the action taken before the current step.
        previous_state: ``(B, 7)`` the state it was taken in.
        state: ``(B, 7)`` the current state.
        previous_history: ``(B, 17)`` the history of the previous step, whose target offset the
            action moved (:func:`advance_target`); ``None``: the target was at the end effector.
    """
    previous_action, previous_state, state = (torch.as_tensor(x, dtype=torch.float32)
                                              for x in (previous_action, previous_state, state))
    target = previous_state[..., :TARGET_OFFSET_DIM]
    if previous_history is not None:
        target = target + torch.as_tensor(previous_history, dtype=torch.float32)[..., PREVIOUS_STEP_DIM:]
    offset = advance_target(target, previous_action) - state[..., :TARGET_OFFSET_DIM]
    return torch.cat([previous_action, state - previous_state, offset], dim=-1)


def observation_history(obs: dict) -> torch.Tensor:
    """The history input ``(17,)`` of a planning observation: from its ``previous_action`` and
    ``previous_state`` (``planning.imagined.robot_start``), zeros when it carries neither; the
    target offset from its ``controller_target``, zeros without one.

    Raises:
        ValueError: only one of the two previous-step keys, or a value of the wrong size or not finite.
    """
    given = [k for k in (PREVIOUS_ACTION_KEY, PREVIOUS_STATE_KEY) if k in obs]
    if len(given) == 1:
        raise ValueError(f"An observation with a previous step needs both {PREVIOUS_ACTION_KEY!r} and "
                         f"{PREVIOUS_STATE_KEY!r}; it has only {given[0]!r}.")
    keys = given + [CONTROLLER_TARGET_KEY] * (CONTROLLER_TARGET_KEY in obs)
    history = torch.zeros(HISTORY_DIM)
    if not keys:
        return history
    sizes = {PREVIOUS_ACTION_KEY: ACTION_DIM, PREVIOUS_STATE_KEY: STATE_DIM, "state": STATE_DIM,
             CONTROLLER_TARGET_KEY: TARGET_OFFSET_DIM}
    values = {}
    for name in [*keys, "state"]:
        value = torch.as_tensor(np.asarray(obs[name], np.float32))
        if value.shape != (sizes[name],) or not torch.isfinite(value).all():
            raise ValueError(f"The observation's {name!r} must be {sizes[name]} finite numbers, got {value.tolist()}.")
        values[name] = value
    if given:
        history[:PREVIOUS_STEP_DIM] = previous_step(values[PREVIOUS_ACTION_KEY], values[PREVIOUS_STATE_KEY],
                                                    values["state"])[:PREVIOUS_STEP_DIM]
    if CONTROLLER_TARGET_KEY in values:
        history[PREVIOUS_STEP_DIM:] = values[CONTROLLER_TARGET_KEY] - values["state"][:TARGET_OFFSET_DIM]
    return history

