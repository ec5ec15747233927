"""The one policy interface every planner uses.

A policy proposes actions for observations of an env: the WidowX envs' dicts with ``image``,
``instruction`` and ``state``, or plain arrays (Gymnasium's MuJoCo envs, dm_control tasks).
Planners call ``sample`` once per rollout step with all candidates stacked in one batch,
so a policy should vectorise over the batch.
"""

from __future__ import annotations

from typing import Protocol, Sequence, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """What SITCOM needs from a policy.

    ``act`` is greedy (one observation -> one action); ``sample`` draws one action per
    observation of a batch at a temperature (the planner's candidates); ``reset`` clears
    any per-episode state.
    """

    def act(self, obs: dict) -> np.ndarray: ...

    def sample(self, obs_batch: dict, temperature: float = 1.0) -> np.ndarray: ...

    def reset(self) -> None: ...


def reads_simulator(policy) -> bool:
    """Whether ``policy`` acts on privileged simulator state rather than its observations.

    True when the policy, the function a ``CallablePolicy`` wraps, or the object a bound
    method belongs to declares ``privileged = True`` (the scripted expert does). Such a policy
    must not propose for imagined rollouts: it would "imagine" from the true state.
    """
    seen = [policy, getattr(policy, "fn", None)]
    seen += [getattr(obj, "__self__", None) for obj in list(seen)]
    return any(getattr(obj, "privileged", False) is True for obj in seen if obj is not None)


def stack_observations(observations: Sequence):
    """Stacks single observations into a batch: arrays gain a leading axis, texts become a list.

    Dict observations give a dict of batches; array observations (e.g. Gymnasium's MuJoCo
    envs) give one array.
    """
    if not observations:
        raise ValueError("stack_observations needs at least one observation.")
    if not isinstance(observations[0], dict):
        return np.stack([np.asarray(o) for o in observations])
    batch = {}
    for key in observations[0]:
        values = [o[key] for o in observations]
        batch[key] = list(values) if isinstance(values[0], str) else np.stack([np.asarray(v) for v in values])
    return batch


def batch_size(obs_batch) -> int:
    """Number of observations in a batch (from its first array entry, or the array itself)."""
    if not isinstance(obs_batch, dict):
        return int(np.asarray(obs_batch).shape[0])
    for value in obs_batch.values():
        if not isinstance(value, (str, list)):
            return int(np.asarray(value).shape[0])
    for value in obs_batch.values():
        if isinstance(value, list):
            return len(value)
    raise ValueError(f"Cannot tell the batch size of an observation batch with keys {sorted(obs_batch)}.")


def check_temperature(value, name: str = "temperature") -> float:
    """A sampling temperature as a float.

    Args:
        value: the temperature; 0 is greedy.
        name: what the caller calls it, for the error message.

    Returns:
        ``float(value)``.

    Raises:
        ValueError: ``value`` is not a finite real number >= 0 (a bool is not a number here).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not np.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}.")
    return float(value)


def check_actions(actions, expected_shape: tuple, policy_name: str) -> np.ndarray:
    """Validates a policy's output on the way out: shape and finiteness, naming the policy.

    Raises:
        ValueError: wrong shape or a NaN/inf entry.
    """
    arr = np.asarray(actions, dtype=np.float32)
    if arr.shape != tuple(expected_shape):
        raise ValueError(f"Policy {policy_name} returned actions of shape {arr.shape}, expected {tuple(expected_shape)}.")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"Policy {policy_name} returned non-finite actions: {arr.tolist()}.")
    return arr
