"""CEM and MPPI: policy-free trajectory optimisation over any rollout backend.

The comparison to Algorithm 1: instead of the policy proposing candidates and acting
greedily inside the rollouts, open-loop action sequences are drawn from a Gaussian over
the whole horizon, rolled out with the same backend (simulator snapshots or the world
model) and scored with the same reward; the Gaussian is refitted ``iterations`` times:

* CEM: to the ``elites`` best sequences (which stay in the next population, so the best
  sequence found is never lost);
* MPPI: to all sequences weighted by ``exp(score / mppi_temperature)`` (the current mean
  sequence is rolled out as one of the candidates).

Open-loop sequences need no observations: with a reward that reads none (task, env or
oracle reward) the simulator backend does not render. The plan is the last population with
its scores; the wrapper executes the best one. The
policy and the wrapper's sampling ``temperature`` are not used; ``num_candidates`` is the
population of each iteration.
"""

from __future__ import annotations

import time

import numpy as np

from .base import PlanResult, check_count, check_horizon, planning_seal
from .policy_guided import needs_real_env, reads_observations, roll_out
from .rewards import make_reward

METHODS = ("cem", "mppi")


class SamplingPlanner:
    """CEM or MPPI over a :class:`~sitcom_gym.planning.base.RolloutBackend`.

    Args:
        backend: where the sequences are rolled out.
        reward: a reward object or registered name (:func:`~sitcom_gym.planning.rewards.make_reward`).
        method: ``"cem"`` or ``"mppi"``.
        iterations: refits of the sampling distribution per decision (>= 1).
        elites: CEM's number of best sequences refitted to (at most the population).
        init_std: initial standard deviation, as a fraction of each action dimension's half range
            (1.0: as wide as the action box, the unit Gaussian of normalised actions).
        mppi_temperature: MPPI's temperature on the scores (> 0).
        seed: seed of the sampling noise (``seed(s)`` reseeds it; the wrapper does so on reset).
    """

    def __init__(self, backend, reward, method: str = "cem", iterations: int = 3, elites: int = 4,
                 init_std: float = 1.0, mppi_temperature: float = 1.0, seed: int | None = 0):
        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}.")
        if not (np.isfinite(init_std) and init_std > 0) or not (np.isfinite(mppi_temperature) and mppi_temperature > 0):
            raise ValueError(f"init_std and mppi_temperature must be finite and > 0, got {init_std!r}, "
                             f"{mppi_temperature!r}.")
        self.backend, self.reward, self.method = backend, make_reward(reward), method
        self.iterations, self.elites = check_count("iterations", iterations), check_count("elites", elites)
        self.init_std, self.mppi_temperature = float(init_std), float(mppi_temperature)
        self.seed(seed)

    def seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)

    def plan(self, real_env, obs, policy, horizon: int, *, num_candidates: int, temperature: float,
             action=None, return_rollouts: bool = False) -> PlanResult:
        """Optimises ``num_candidates`` open-loop sequences of ``horizon`` actions (``action`` seeds step 1)."""
        with planning_seal(self.backend, real_env):  # sealed while the sequences are imagined
            return self._optimise(real_env, obs, check_horizon(horizon), check_count("num_candidates", num_candidates),
                                  action, return_rollouts)

    def _optimise(self, real_env, obs, horizon: int, n: int, action, return_rollouts: bool) -> PlanResult:
        space = real_env.action_space
        low, high = np.asarray(space.low, np.float32), np.asarray(space.high, np.float32)
        mean = np.broadcast_to((low + high) / 2, (horizon, *low.shape)).copy()
        if action is not None:
            mean[0] = np.clip(np.asarray(action, np.float32).reshape(low.shape), low, high)
        std = np.broadcast_to(self.init_std * (high - low) / 2, mean.shape).copy()
        min_std = 1e-3 * (high - low) / 2
        k = min(self.elites, n)
        elites = None
        t_rollout = t_score = 0.0
        for it in range(self.iterations):
            samples = np.clip(mean + std * self.rng.standard_normal((n, *mean.shape)), low, high).astype(np.float32)
            if self.method == "cem" and elites is not None:
                samples[:k] = elites
            elif self.method == "mppi":
                samples[0] = mean
            last = it + 1 == self.iterations
            t0 = time.perf_counter()
            rollouts = roll_out(self.backend, real_env, obs, samples[:, 0], horizon, lambda t, _: samples[:, t],
                                record_frames=return_rollouts and last, with_real_env=needs_real_env(self.reward),
                                observe=reads_observations(self.reward))
            t1 = time.perf_counter()
            try:
                scores = np.asarray(self.reward.score(rollouts), dtype=np.float64)
            finally:
                self.backend.stop()
            t_rollout, t_score = t_rollout + t1 - t0, t_score + time.perf_counter() - t1
            if self.method == "cem":
                elites = samples[np.argsort(-scores, kind="stable")[:k]]
                mean, std = elites.mean(0), np.maximum(elites.std(0), min_std)
            else:
                w = np.exp((scores - scores.max()) / self.mppi_temperature)
                w /= w.sum()
                mean = np.einsum("i,i...->...", w, samples)
                std = np.maximum(np.sqrt(np.einsum("i,i...->...", w, (samples - mean) ** 2)), min_std)
        info = {"method": self.method, "iterations": self.iterations, "terminated": rollouts.terminated}
        return PlanResult(actions=rollouts.actions, scores=scores, frames=rollouts.frames, info=info,
                          timings={"rollout": t_rollout, "score": t_score})

    def close(self) -> None:
        """Releases the backend's resources (EnvSim's worker pool)."""
        close = getattr(self.backend, "close", None)
        if callable(close):
            close()
