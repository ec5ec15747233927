"""What the SITCOM wrapper knows about a planner, and what planners hand to rewards.

The planning package is layered, each module importing only those above it::

    base  <-  backends (snapshots, envsim, imagined)  <-  rewards (rewards, reward_model,
    perceived, reward_ranker)  <-  algorithms (policy_guided, trajopt)  <-  factory

Two small interfaces keep planning algorithms apart from where rollouts happen:

* a :class:`RolloutBackend` starts ``n`` copies of the real env's current state and steps
  them all with one batch of actions (simulator snapshots in :mod:`.envsim`, the learned
  world model in :mod:`.imagined`);
* a :class:`Planner` turns the real observation into ``n`` scored action sequences::

      result = planner.plan(real_env, obs, policy, horizon, num_candidates=5, temperature=1.0)
      best = result.actions[result.best_index]

Algorithm 1 of the paper (:class:`~sitcom_gym.planning.policy_guided.PolicyGuidedPlanner`)
and CEM/MPPI (:mod:`.trajopt`) are planners over any backend. Rewards score a
:class:`Rollouts` batch, so any reward works with any backend that provides what it reads
(privileged infos, final frames, per-step env rewards, or the real env to replay in).

A planner whose rollouts are imagined plans with the real env sealed (:func:`sealed`): any read
of its privileged simulator state raises, except inside the oracle's declared scoring replay
(:func:`unsealed`).
"""

from __future__ import annotations

import contextlib
import dataclasses
from typing import Any, Protocol, runtime_checkable

import numpy as np

from sitcom_gym.catalog import ACTION_DIM


@dataclasses.dataclass
class Rollouts:
    """A batch of ``n`` candidate rollouts of length ``l`` from one real state.

    Attributes:
        initial_obs: the real observation the rollouts start from (single, unbatched).
        actions: (n, l, action_dim) float32 action sequences; ``actions[:, 0]`` are the first actions.
        final_obs: batched final observations (a dict such as ``image`` (n, H, W, 3),
            ``state``, ``instruction`` list, or an (n, ...) array) or ``None``.
        final_infos: per-candidate env ``info`` of the final step (privileged state;
            only from a simulator), or ``None`` for imagined rollouts.
        real_env: the unwrapped real env, given only to rewards that replay in the simulator
            (``needs_real_env = True``: :class:`~sitcom_gym.planning.rewards.OracleReward`);
            ``None`` for every other reward, so they cannot read privileged state. The rollouts
            left it as it was when they started.
        frames: (n, l + 1, H, W, 3) uint8 frames of every rollout step, when recorded.
        states: (n, l + 1, state_dim) float32 proprio state of every rollout step (the start
            state first), when the observations carry a ``state``; imagined rollouts give the
            world model's predicted states. ``None`` when the observations have no ``state``
            or the backend skipped them (``observe=False``).
        rewards: (n, l) the backend's per-step rewards (0 after a candidate terminated).
        terminated: (n,) whether each candidate's episode ended inside the rollout.
    """

    initial_obs: Any
    actions: np.ndarray
    final_obs: Any = None
    final_infos: list[dict] | None = None
    real_env: Any = None
    frames: np.ndarray | None = None
    states: np.ndarray | None = None
    rewards: np.ndarray | None = None
    terminated: np.ndarray | None = None

    @property
    def num_candidates(self) -> int:
        return int(self.actions.shape[0])


@dataclasses.dataclass
class PlanResult:
    """What a planner returns: candidate sequences, one score each, and diagnostics.

    Attributes:
        actions: (n, l, action_dim) float32 candidate action sequences.
        scores: (n,) float64 score of each candidate (higher is better).
        frames: (n, l + 1, H, W, 3) uint8 rolled-out frames when asked for, else ``None``.
        info: planner diagnostics that are a function of the inputs (e.g. final infos).
        timings: wall-clock seconds of the planner's parts (they differ between identical calls).
    """

    actions: np.ndarray
    scores: np.ndarray
    frames: np.ndarray | None = None
    info: dict = dataclasses.field(default_factory=dict)
    timings: dict = dataclasses.field(default_factory=dict)

    @property
    def best_index(self) -> int:
        """Index of the highest score (the first one on ties)."""
        return int(np.argmax(self.scores))


@dataclasses.dataclass
class BatchStep:
    """What one step of all ``n`` copies gives (copies that terminated earlier stay as they ended).

    Attributes:
        obs: the batched observations of every copy (finished copies repeat their last one).
        rewards: (n,) this step's reward (0 for copies that had already terminated).
        terminated: (n,) whether each copy's episode has ended (now or earlier).
        infos: per-copy env ``info`` of its latest step, or ``None`` (imagined rollouts).
    """

    obs: Any
    rewards: np.ndarray
    terminated: np.ndarray
    infos: list[dict] | None = None


@runtime_checkable
class RolloutBackend(Protocol):
    """``n`` copies of the real env's current state, stepped together.

    ``start`` must leave the real env as it found it, and ``stop`` (always called, also after
    an error) must leave it exactly as it was before ``start``. A backend reads what it needs
    of the real env at ``start`` (its snapshot, or what the robot reports); a backend that sets
    ``imagined = True`` plans with the real env sealed and may read only what a real robot has.
    """

    def start(self, real_env, obs, n: int, observe: bool = True) -> None:
        """Starts ``n`` copies from the real env's current state (``obs`` is its observation).

        With ``observe=False`` the caller needs no observations of the copies (open-loop
        actions scored from infos or rewards): a backend may then skip rendering and give
        ``obs=None`` in every :class:`BatchStep`. Callers pass it only when ``False``.
        """

    def step(self, actions: np.ndarray) -> BatchStep:
        """Steps every copy that has not terminated with its row of ``actions`` (n, action_dim)."""

    def stop(self) -> None:
        """Ends the rollouts; the real env is bit-identical to before ``start``."""

    def idle_actions(self, actions: np.ndarray) -> np.ndarray:
        """What a finished copy records for the steps after its episode ended."""


@runtime_checkable
class Planner(Protocol):
    """The interface the SITCOM wrapper uses.

    ``plan`` must leave ``real_env`` exactly as it found it (bit-identical simulator state).
    ``action`` is the caller's own proposal (one of the candidates), or ``None``. ``obs`` is the
    real env's observation as it returned it. A planner that imagines sets ``imagined = True``.
    """

    def plan(self, real_env, obs, policy, horizon: int, *, num_candidates: int, temperature: float,
             action: np.ndarray | None = None, return_rollouts: bool = False) -> PlanResult: ...


@runtime_checkable
class Reward(Protocol):
    """Scores a batch of rollouts: ``score(rollouts) -> (n,)`` floats."""

    def score(self, rollouts: Rollouts) -> np.ndarray: ...


def check_first_actions(first_actions, action_dim: int = ACTION_DIM) -> np.ndarray:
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


def check_count(name: str, value) -> int:
    """An int >= 1 (numbers of candidates, iterations, ...)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be an int >= 1, got {value!r}.")
    return int(value)


def replicate_observation(obs, n: int):
    """A batch of ``n`` copies of one observation (arrays get a leading axis, texts a list)."""
    if not isinstance(obs, dict):
        return np.repeat(np.asarray(obs)[None], n, axis=0)
    return {k: [v] * n if isinstance(v, str) else np.repeat(np.asarray(v)[None], n, axis=0) for k, v in obs.items()}


def observation_frames(obs_batch) -> np.ndarray | None:
    """The (n, H, W, 3) images of a batch of observations, or ``None`` when they have none."""
    if isinstance(obs_batch, dict) and "image" in obs_batch:
        return np.asarray(obs_batch["image"])
    return None


def _seal_of(env, method: str, reason: str):
    base = getattr(env, "unwrapped", env)
    enter = getattr(base, method, None)
    return enter(reason) if callable(enter) else contextlib.nullcontext(base)


def sealed(env, reason: str):
    """``env.sealed(reason)`` (every read of the simulator's privileged state raises
    :class:`~sitcom_gym.envs.base.SimulatorSealedError`) where the env can be sealed (the WidowX
    tasks), else a block that does nothing."""
    return _seal_of(env, "sealed", reason)


def unsealed(env, reason: str):
    """``env.unsealed(reason)``: the declared exception to :func:`sealed` (the oracle's scoring replay)."""
    return _seal_of(env, "unsealed", reason)


def planning_seal(planner, env):
    """The seal a decision runs under: :func:`sealed` when the planner (or backend) imagines
    (``imagined = True``), else nothing (simulator rollouts read the simulator by design)."""
    if getattr(planner, "imagined", False):
        return sealed(env, "world-model planning")
    return contextlib.nullcontext(getattr(env, "unwrapped", env))
