"""The simulator backend: candidates rolled out in copies of the real simulator, kept as snapshots.

:class:`SimBackend` is the rollout backend: each candidate keeps its own simulator snapshot
(:mod:`.snapshots`: the WidowX tasks, any Gymnasium ``MujocoEnv``, dm_control suite tasks
through :class:`~sitcom_gym.envs.dmc.DMControlEnv`). A step restores a candidate's snapshot,
applies its action and takes the new snapshot: the real env is never rebuilt and its history
never replayed (the SITCOM authors' copy-by-replay is why their planning took 21-160 s).
The real state is restored at the end, so planning leaves the real env bit-identical.

With ``workers > 0`` the simulator steps run in a pool of worker processes, each holding its
own copy of the env (rebuilt once from the env's constructor arguments or Gymnasium spec);
workers receive snapshots and actions, never a history.

SITCOM-EnvSim is Algorithm 1 on this backend (:class:`~sitcom_gym.planning.factory.EnvSimPlanner`);
the oracle reward replays imagined plans on it (:class:`~sitcom_gym.planning.rewards.OracleReward`).
"""

from __future__ import annotations

import numpy as np

from sitcom_gym.policies.protocol import stack_observations

from .base import BatchStep
from .snapshots import OwnSnapshots, snapshots_for


def step_from_states(env, states: list, actions: np.ndarray, snapshots=None, render: bool = True) -> list[tuple]:
    """From each snapshot, applies one action: ``[(state', obs, reward, terminated, info), ...]``.

    With ``render=False`` and an env that can step without observing (``advance``, as the
    WidowX env), nothing is rendered and ``obs`` is ``None``. Leaves ``env`` in the last
    candidate's new state; callers restore what they need. ``snapshots`` defaults to the
    env's own ``get_sim_state``/``set_sim_state``.
    """
    snapshots = snapshots or OwnSnapshots()
    advance = None if render else getattr(env, "advance", None)
    out = []
    for state, action in zip(states, actions):
        snapshots.set(env, state)
        if advance is not None:
            obs, (reward, terminated, info) = None, advance(action)
        else:
            obs, reward, terminated, _, info = env.step(action)
        out.append((snapshots.get(env), obs, float(reward), bool(terminated), info))
    return out


def _env_recipe(env) -> tuple:
    """What rebuilds an identical env in a worker process.

    Raises:
        ValueError: the env cannot be rebuilt identically from its arguments.
    """
    from sitcom_gym.envs import is_widowx

    if is_widowx(env):
        return ("widowx", {"task": env.task.name, "domain": env.domain.name, "image_size": env.image_size,
                           "terminate_on_success": env.terminate_on_success})
    from sitcom_gym.envs.dmc import DMControlEnv

    if not isinstance(env, DMControlEnv) and getattr(env, "spec", None) is not None:
        return ("gym", env.spec)
    raise ValueError(f"workers > 0 needs an env that a worker process can rebuild identically (a WidowX task or a "
                     f"Gymnasium-registered env); {type(env).__name__} is not one (dm_control tasks change their "
                     f"model at each reset). Use workers=0.")


_WORKER = None  # (env, snapshots) of this worker process


def _worker_init(recipe: tuple) -> None:
    global _WORKER
    kind, args = recipe
    if kind == "widowx":
        from sitcom_gym.envs import WidowXEnv

        env = WidowXEnv(**args)
    else:
        import gymnasium as gym

        import sitcom_gym  # noqa: F401  (registers the project's ids)

        env = gym.make(args).unwrapped
    _WORKER = (env, snapshots_for(env))


def _worker_step(job) -> list[tuple]:
    states, actions, observe = job
    env, snapshots = _WORKER
    return step_from_states(env, states, actions, snapshots, render=observe)


class SimBackend:
    """``n`` copies of the real simulator as snapshots (a :class:`~sitcom_gym.planning.base.RolloutBackend`).

    Args:
        workers: worker processes for the simulator steps (0: in-process).
    """

    def __init__(self, workers: int = 0):
        if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 0:
            raise ValueError(f"workers must be an int >= 0, got {workers!r}.")
        self.workers = int(workers)
        self._pool = None
        self._pool_recipe = None
        self._env = None

    def check(self, env) -> None:
        """Raises a clear error now if ``env`` cannot be snapshotted (or rebuilt in workers)."""
        base = getattr(env, "unwrapped", env)
        snapshots_for(base)
        if self.workers:
            _env_recipe(base)

    def start(self, real_env, obs, n: int, observe: bool = True) -> None:
        env = getattr(real_env, "unwrapped", real_env)
        self._snapshots = snapshots_for(env)
        self._env, self._start = env, self._snapshots.get(env)
        self._states, self._obs, self._infos = [self._start] * n, [obs] * n, [None] * n
        self._done = np.zeros(n, bool)
        self._observe = bool(observe)

    def step(self, actions: np.ndarray) -> BatchStep:
        live = np.flatnonzero(~self._done)
        rewards = np.zeros(len(self._done))
        for i, (state, obs, reward, terminated, info) in zip(live, self._step([self._states[i] for i in live],
                                                                               actions[live])):
            self._states[i], self._obs[i], self._infos[i] = state, obs, info
            rewards[i], self._done[i] = reward, terminated
        obs = stack_observations(self._obs) if self._observe else None
        return BatchStep(obs, rewards, self._done.copy(), list(self._infos))

    def stop(self) -> None:
        """Restores the real env's state from :meth:`start` (safe to call again)."""
        if self._env is not None:
            self._snapshots.set(self._env, self._start)

    def idle_actions(self, actions: np.ndarray) -> np.ndarray:
        return self._snapshots.idle_actions(self._env, actions)

    def _step(self, states, actions):
        if self.workers == 0 or len(states) <= 1:
            return step_from_states(self._env, states, actions, self._snapshots, render=self._observe)
        pool = self._get_pool(self._env)
        chunks = [c for c in np.array_split(np.arange(len(states)), self.workers) if len(c)]
        parts = pool.map(_worker_step, [([states[i] for i in c], actions[c], self._observe) for c in chunks])
        return [r for part in parts for r in part]

    def _get_pool(self, env):
        recipe = _env_recipe(env)
        if self._pool is None or recipe != self._pool_recipe:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            self.close()
            # spawn: forking a process that holds a GL context is unsafe.
            self._pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"),
                                             initializer=_worker_init, initargs=(recipe,))
            self._pool_recipe = recipe
        return self._pool

    def close(self) -> None:
        """Shuts the worker pool down (if any)."""
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
