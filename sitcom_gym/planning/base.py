"""What the SITCOM wrapper knows about a planner, and what planners hand to rewards.

A planner turns the real observation and ``n`` first actions into ``n`` action
sequences of length ``horizon`` with one score each::

    result = planner.plan(real_env, obs, first_actions, policy, horizon)
    best = result.actions[np.argmax(result.scores)]

EnvSim, the world-model planner and the CEM/MPPI planners all fit behind this one
method. Rewards score a :class:`Rollouts` batch, so any reward works with any planner
that provides what it reads (privileged infos, final frames, or the real env to replay in).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol, runtime_checkable

import numpy as np


@dataclasses.dataclass
class Rollouts:
    """A batch of ``n`` candidate rollouts of length ``l`` from one real state.

    Attributes:
        initial_obs: the real observation the rollouts start from (single, unbatched).
        actions: (n, l, 7) float32 action sequences; ``actions[:, 0]`` are the first actions.
        final_obs: batched final observations (``image`` (n, H, W, 3), ``state``,
            ``instruction`` list) or ``None`` when the planner has none.
        final_infos: per-candidate env ``info`` of the final step (privileged state;
            only from a simulator), or ``None`` for imagined rollouts.
        real_env: the unwrapped real env, given only to rewards that replay in the simulator
            (``needs_real_env = True``: :class:`~sitcom_gym.planning.rewards.OracleReward`);
            ``None`` for every other reward, so they cannot read privileged state.
        start_state: the real env's ``SimState`` when planning began (with ``real_env`` only).
        frames: (n, l + 1, H, W, 3) uint8 frames of every rollout step, when recorded.
    """

    initial_obs: dict
    actions: np.ndarray
    final_obs: dict | None = None
    final_infos: list[dict] | None = None
    real_env: Any = None
    start_state: Any = None
    frames: np.ndarray | None = None

    @property
    def num_candidates(self) -> int:
        return int(self.actions.shape[0])


@dataclasses.dataclass
class PlanResult:
    """What a planner returns: candidate sequences, one score each, and diagnostics.

    Attributes:
        actions: (n, l, 7) float32 candidate action sequences.
        scores: (n,) float64 reward of each candidate's final state (higher is better).
        frames: (n, l + 1, H, W, 3) uint8 rolled-out frames when asked for, else ``None``.
        info: planner-specific diagnostics (e.g. timings).
    """

    actions: np.ndarray
    scores: np.ndarray
    frames: np.ndarray | None = None
    info: dict = dataclasses.field(default_factory=dict)

    @property
    def best_index(self) -> int:
        """Index of the highest score (the first one on ties)."""
        return int(np.argmax(self.scores))


@runtime_checkable
class Planner(Protocol):
    """The interface the SITCOM wrapper uses.

    ``plan`` must leave ``real_env`` exactly as it found it (bit-identical simulator state).
    """

    def plan(self, real_env, obs: dict, first_actions: np.ndarray, policy, horizon: int,
             return_rollouts: bool = False) -> PlanResult: ...


@runtime_checkable
class Reward(Protocol):
    """Scores the final states of a batch of rollouts: ``score(rollouts) -> (n,)`` floats."""

    def score(self, rollouts: Rollouts) -> np.ndarray: ...


def check_first_actions(first_actions, action_dim: int = 7) -> np.ndarray:
    """Validates an (n, action_dim) batch of first actions (finite, n >= 1)."""
    arr = np.asarray(first_actions, dtype=np.float32)
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] != action_dim:
        raise ValueError(f"first_actions must have shape (n >= 1, {action_dim}), got {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"first_actions contain NaN or inf: {arr.tolist()}.")
    return arr


def check_horizon(horizon) -> int:
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"horizon must be an int >= 1, got {horizon!r}.")
    return int(horizon)


def replicate_observation(obs: dict, n: int) -> dict:
    """A batch of ``n`` copies of one observation (arrays get a leading axis, texts a list)."""
    return {k: [v] * n if isinstance(v, str) else np.repeat(np.asarray(v)[None], n, axis=0) for k, v in obs.items()}
