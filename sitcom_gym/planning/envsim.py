"""EnvSim planning: roll candidates out in the task simulator itself.

Each candidate keeps its own simulator snapshot (``SimState``). A rollout step restores
a candidate's snapshot, applies its action, and takes the new snapshot: the real env is
never rebuilt and its history never replayed (the SITCOM authors' copy-by-replay is why
their planning took 21-160 s). The policy runs once per rollout step on all ``n``
candidates' observations stacked in one batch. The real state is restored at the end,
so planning leaves the real env bit-identical.

With ``workers > 0`` the simulator steps run in a pool of worker processes, each holding
its own copy of the env (built once from the env's constructor arguments); workers
receive snapshots and actions, never a history.
"""

from __future__ import annotations

import time

import numpy as np

from sitcom_gym.policies.protocol import check_actions, stack_observations

from .base import PlanResult, Rollouts, check_first_actions, check_horizon


def require_sim_state(env) -> None:
    """Raises TypeError unless ``env`` can save and restore its simulator state."""
    base = getattr(env, "unwrapped", env)
    missing = [m for m in ("get_sim_state", "set_sim_state", "observation") if not callable(getattr(base, m, None))]
    if missing:
        raise TypeError(f"EnvSim planning needs an env with get_sim_state/set_sim_state/observation; "
                        f"{type(base).__name__} lacks {missing}.")


def step_from_states(env, states: list, actions: np.ndarray, render: bool = True) -> list[tuple]:
    """From each snapshot, applies one action: ``[(state', obs, reward, terminated, info), ...]``.

    With ``render=False`` and an env that can step without observing (``advance``, as the
    WidowX env), nothing is rendered and ``obs`` is ``None``. Leaves ``env`` in the last
    candidate's new state; callers restore what they need.
    """
    advance = None if render else getattr(env, "advance", None)
    out = []
    for state, action in zip(states, actions):
        env.set_sim_state(state)
        if advance is not None:
            obs, (reward, terminated, info) = None, advance(action)
        else:
            obs, reward, terminated, _, info = env.step(action)
        out.append((env.get_sim_state(), obs, float(reward), bool(terminated), info))
    return out


def _env_spec(env) -> dict:
    """Constructor arguments that rebuild an identical WidowX env in a worker process."""
    return {"task": env.task.name, "domain": env.domain.name, "image_size": env.image_size,
            "terminate_on_success": env.terminate_on_success}


_WORKER_ENV = None


def _worker_init(spec: dict) -> None:
    global _WORKER_ENV
    from sitcom_gym.envs import WidowXEnv

    _WORKER_ENV = WidowXEnv(**spec)


def _worker_step(states_and_actions) -> list[tuple]:
    states, actions = states_and_actions
    return step_from_states(_WORKER_ENV, states, actions)


class EnvSimPlanner:
    """Policy-guided rollouts in the real simulator via snapshots (Algorithm 1 with ``f_dyn`` = sim).

    Args:
        reward: a :class:`~sitcom_gym.planning.base.Reward`, or ``"task"`` (privileged task
            reward, default) or ``"learned"`` (shipped image reward model).
        workers: number of worker processes for the simulator steps (0: in-process).
    """

    def __init__(self, reward="task", workers: int = 0):
        from .rewards import make_reward

        if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 0:
            raise ValueError(f"workers must be an int >= 0, got {workers!r}.")
        self.reward = make_reward(reward)
        self.workers = int(workers)
        self._pool = None
        self._pool_spec = None

    def plan(self, real_env, obs: dict, first_actions: np.ndarray, policy, horizon: int,
             return_rollouts: bool = False) -> PlanResult:
        """Rolls every first action out ``horizon`` steps with the policy acting greedily.

        Args:
            real_env: the (unwrapped) WidowX env; restored bit-identically before returning.
            obs: the current real observation.
            first_actions: (n, 7) first actions, one per candidate.
            policy: a :class:`~sitcom_gym.policies.protocol.Policy`; ``sample(batch, 0.0)``
                gives its greedy actions.
            horizon: rollout length ``l`` (the first action counts as step 1).
            return_rollouts: also return every rolled-out frame.
        """
        env = real_env.unwrapped
        require_sim_state(env)
        first_actions = check_first_actions(first_actions)
        horizon = check_horizon(horizon)
        n = len(first_actions)
        start = env.get_sim_state()
        t0 = time.perf_counter()
        policy_time = 0.0

        actions = np.zeros((n, horizon, first_actions.shape[1]), np.float32)
        states = [start] * n
        final_obs, final_infos = [obs] * n, [None] * n
        done = np.zeros(n, bool)
        frames = None
        if return_rollouts:
            frames = np.repeat(np.asarray(obs["image"])[None, None], n, axis=0).repeat(horizon + 1, axis=1)
        step_actions = first_actions
        try:
            for t in range(horizon):
                live = np.flatnonzero(~done)
                actions[live, t] = step_actions[live]
                actions[done, t] = _hold(actions[done, t - 1]) if t > 0 else 0.0
                results = self._step(env, [states[i] for i in live], step_actions[live])
                for i, (state, o, _, terminated, info) in zip(live, results):
                    states[i], final_obs[i], final_infos[i] = state, o, info
                    done[i] = terminated
                    if frames is not None:
                        frames[i, t + 1:] = o["image"]
                if t + 1 < horizon and not done.all():
                    p0 = time.perf_counter()
                    greedy = policy.sample(stack_observations(final_obs), temperature=0.0)
                    policy_time += time.perf_counter() - p0
                    step_actions = check_actions(greedy, (n, first_actions.shape[1]), type(policy).__name__)
        finally:
            env.set_sim_state(start)

        # Only a reward that replays in the simulator (the oracle) is handed the real env.
        replays = getattr(self.reward, "needs_real_env", False)
        rollouts = Rollouts(initial_obs=obs, actions=actions, final_obs=stack_observations(final_obs),
                            final_infos=final_infos, real_env=env if replays else None,
                            start_state=start if replays else None, frames=frames)
        scores = np.asarray(self.reward.score(rollouts), dtype=np.float64)
        env.set_sim_state(start)  # a replaying reward may have moved the sim
        info = {"rollout_time": time.perf_counter() - t0, "policy_time": policy_time,
                "terminated_early": done.copy(), "final_infos": final_infos}
        return PlanResult(actions=actions, scores=scores, frames=frames, info=info)

    def _step(self, env, states, actions):
        if self.workers == 0 or len(states) == 1:
            return step_from_states(env, states, actions)
        pool = self._get_pool(env)
        chunks = [c for c in np.array_split(np.arange(len(states)), self.workers) if len(c)]
        parts = pool.map(_worker_step, [([states[i] for i in c], actions[c]) for c in chunks])
        return [r for part in parts for r in part]

    def _get_pool(self, env):
        spec = _env_spec(env)
        if self._pool is None or spec != self._pool_spec:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            self.close()
            # spawn: forking a process that holds a GL context is unsafe.
            self._pool = ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"),
                                             initializer=_worker_init, initargs=(spec,))
            self._pool_spec = spec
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


def _hold(actions: np.ndarray) -> np.ndarray:
    """'Stay put' actions after a candidate's episode ended: no motion, same gripper command."""
    held = np.zeros_like(actions)
    held[..., 6] = actions[..., 6]
    return held
