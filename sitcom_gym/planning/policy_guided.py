"""Algorithm 1 of the SITCOM paper, once, over any rollout backend.

At each decision the policy proposes ``n`` first actions at a sampling temperature (the
caller's own action, if any, is one of them); every candidate is rolled out ``horizon``
steps in ``n`` copies of the real state with the policy acting greedily, as in the paper's
Algorithm 1, or sampled at a rollout temperature, as its text describes (one batched
policy call per step); a reward scores the rollouts; the wrapper executes the best.
Where the copies live is the backend's business: simulator snapshots
(:class:`~sitcom_gym.planning.envsim.SimBackend`) or the learned world model
(:class:`~sitcom_gym.planning.imagined.WorldModelBackend`). On an imagined backend the whole
decision (proposing, imagining, scoring) runs with the real env sealed
(:func:`~sitcom_gym.planning.base.planning_seal`): only the oracle's declared replay reads it.

:func:`roll_out` is the shared inner loop: CEM/MPPI (:mod:`.trajopt`) call it with
open-loop action sequences instead of the policy.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from sitcom_gym.policies.protocol import check_actions, check_temperature

from .base import PlanResult, Rollouts, check_count, check_first_actions, check_horizon, observation_frames, \
    planning_seal, replicate_observation
from .rewards import make_reward


def roll_out(backend, real_env, obs, first_actions: np.ndarray, horizon: int,
             next_actions: Callable[[int, object], np.ndarray], record_frames: bool = False,
             with_real_env: bool = False, observe: bool = True) -> Rollouts:
    """Rolls ``n`` candidates out ``horizon`` steps from the real state; the real env is restored.

    Args:
        backend: a :class:`~sitcom_gym.planning.base.RolloutBackend`.
        real_env: the unwrapped real env.
        obs: its current observation.
        first_actions: (n, action_dim) actions of step 1.
        horizon: rollout length ``l``.
        next_actions: ``next_actions(t, batch_obs) -> (n, action_dim)``, the actions of step
            ``t + 1`` (t = 1 .. l - 1) given the batched observations after step ``t``.
        record_frames: keep every rolled-out frame (observations with an ``image``).
        with_real_env: put the real env into the rollouts (only for a reward with
            ``needs_real_env``, the oracle; every other reward gets ``None``).
        observe: ``False`` when neither ``next_actions`` nor the reward reads observations
            (open-loop sequences, a reward of infos or rewards): the backend may skip rendering,
            and ``next_actions`` and ``final_obs`` may then get ``None``.

    Returns:
        The :class:`Rollouts`; a candidate whose episode ended records
        ``backend.idle_actions`` for its remaining steps and earns no more reward
        (``rewards`` is ``None`` when the backend gives none). ``states`` holds every step's
        proprio state when the observations carry one (else ``None``); a finished candidate
        repeats its last.
    """
    n, dim = first_actions.shape
    actions = np.zeros((n, horizon, dim), np.float32)
    rewards = np.zeros((n, horizon))
    done = np.zeros(n, bool)
    start_frames = observation_frames(replicate_observation(obs, 1)) if record_frames else None
    frames = None if start_frames is None else np.repeat(start_frames[:, None], n, 0).repeat(horizon + 1, 1)
    start_state = obs.get("state") if isinstance(obs, dict) else None
    states = None if start_state is None else np.repeat(
        np.asarray(start_state, np.float32)[None, None], n, 0).repeat(horizon + 1, 1)
    step_actions = first_actions
    if observe or record_frames:
        backend.start(real_env, obs, n)
    else:
        backend.start(real_env, obs, n, observe=False)
    try:
        for t in range(horizon):
            actions[~done, t] = step_actions[~done]
            if done.any():
                actions[done, t] = backend.idle_actions(actions[done, t - 1])
            out = backend.step(actions[:, t])
            if out.rewards is None:  # a backend without rewards (a world model with no reward_fn)
                rewards = None
            elif rewards is not None:
                rewards[:, t] = out.rewards
            done = np.asarray(out.terminated, bool)
            if frames is not None:
                frames[:, t + 1] = observation_frames(out.obs)
            if states is not None:
                if isinstance(out.obs, dict) and "state" in out.obs:
                    states[:, t + 1] = out.obs["state"]
                else:  # a backend that skipped observations (observe=False)
                    states = None
            if t + 1 < horizon and not done.all():
                step_actions = next_actions(t + 1, out.obs)
    finally:
        backend.stop()
    return Rollouts(initial_obs=obs, actions=actions, final_obs=out.obs, final_infos=out.infos, frames=frames,
                    states=states, rewards=rewards, terminated=done, real_env=real_env if with_real_env else None)


def needs_real_env(reward) -> bool:
    """Whether ``reward`` replays in the simulator and so is handed the real env (the oracle only)."""
    return bool(getattr(reward, "needs_real_env", False))


def reads_observations(reward) -> bool:
    """Whether ``reward`` reads the rollouts' observations (unknown rewards are assumed to)."""
    return bool(getattr(reward, "reads_observations", True))


def propose_first_actions(policy, obs, num_candidates: int, temperature: float, action_dim: int,
                          action=None) -> np.ndarray:
    """The caller's action (if any) plus policy samples at ``temperature``: (n, action_dim) float32."""
    proposals = [] if action is None else [np.asarray(action, np.float32).reshape(1, action_dim)]
    k = num_candidates - len(proposals)
    if k > 0:
        sampled = policy.sample(replicate_observation(obs, k), temperature=temperature)
        proposals.append(check_actions(sampled, (k, action_dim), type(policy).__name__))
    return np.concatenate(proposals).astype(np.float32)


class PolicyGuidedPlanner:
    """Algorithm 1: policy-proposed candidates, policy rollouts, scored by a reward.

    Args:
        backend: where candidates are rolled out (a :class:`~sitcom_gym.planning.base.RolloutBackend`).
        reward: a :class:`~sitcom_gym.planning.base.Reward` or a registered name
            (:func:`~sitcom_gym.planning.rewards.make_reward`).
        rollout_temperature: sampling temperature of the policy's actions after the first one;
            0 (default) is greedy, as in the paper's Algorithm 1. Sampled rollouts make the
            ``n`` plans differ beyond their first actions.
    """

    def __init__(self, backend, reward, rollout_temperature: float = 0.0):
        self.backend = backend
        self.reward = make_reward(reward)
        self.rollout_temperature = check_temperature(rollout_temperature, "rollout_temperature")

    @property
    def imagined(self) -> bool:
        """Whether the policy acts on imagined observations (the wrapper then refuses privileged policies)."""
        return bool(getattr(self.backend, "imagined", False))

    def plan(self, real_env, obs, policy, horizon: int, *, num_candidates: int, temperature: float,
             action=None, return_rollouts: bool = False) -> PlanResult:
        """Proposes ``num_candidates`` first actions, rolls each out ``horizon`` steps and scores them.

        Args:
            real_env: the unwrapped real env; left bit-identical.
            obs: its current observation.
            policy: a :class:`~sitcom_gym.policies.protocol.Policy`; ``sample(batch, 0.0)`` is greedy.
            horizon: rollout length ``l`` (the first action counts as step 1).
            num_candidates: ``n``.
            temperature: sampling temperature of the first actions.
            action: the caller's own first action (one of the ``n``), or ``None``.
            return_rollouts: also return every rolled-out frame.
        """
        dim = int(np.prod(real_env.action_space.shape))
        n = check_count("num_candidates", num_candidates)
        with planning_seal(self, real_env):
            first = propose_first_actions(policy, obs, n, temperature, dim, action)
            return self.plan_first_actions(real_env, obs, first, policy, horizon, return_rollouts)

    def plan_first_actions(self, real_env, obs, first_actions, policy, horizon: int,
                           return_rollouts: bool = False) -> PlanResult:
        """Algorithm 1 from given first actions (n, action_dim): e.g. the same ones for two backends."""
        horizon = check_horizon(horizon)
        first = check_first_actions(first_actions, int(np.prod(real_env.action_space.shape)))
        n, dim = first.shape
        policy_time = 0.0

        def follow(t, batch):
            nonlocal policy_time
            p0 = time.perf_counter()
            out = policy.sample(batch, temperature=self.rollout_temperature)
            policy_time += time.perf_counter() - p0
            return check_actions(out, (n, dim), type(policy).__name__)

        t0 = time.perf_counter()
        with planning_seal(self, real_env):
            rollouts = roll_out(self.backend, real_env, obs, first, horizon, follow, record_frames=return_rollouts,
                                with_real_env=needs_real_env(self.reward))
            t1 = time.perf_counter()
            try:
                scores = np.asarray(self.reward.score(rollouts), dtype=np.float64)
            finally:
                self.backend.stop()  # a reward that replays in the simulator may have moved it
        info = {"terminated": rollouts.terminated}
        if rollouts.final_infos is not None:
            info["final_infos"] = rollouts.final_infos
        if rollouts.final_obs is not None and "state" in rollouts.final_obs:
            info["final_states"] = np.asarray(rollouts.final_obs["state"], np.float32)
        timings = {"rollout": t1 - t0, "policy": policy_time, "score": time.perf_counter() - t1}
        return PlanResult(actions=rollouts.actions, scores=scores, frames=rollouts.frames, info=info, timings=timings)

    def close(self) -> None:
        """Releases the backend's resources (EnvSim's worker pool)."""
        close = getattr(self.backend, "close", None)
        if callable(close):
            close()
