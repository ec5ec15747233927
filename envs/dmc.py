"""dm_control suite tasks as Gymnasium envs, with simulator snapshots for planning.

A thin adapter of our own (no ``shimmy``)::

    env = DMControlEnv("reacher", "easy")             # or gym.make("DMC-reacher-easy-v0")
    obs, info = env.reset(seed=0)                      # obs: the suite's observations, flattened
    state = env.get_sim_state()                        # physics + step counter + task RNG
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    env.set_sim_state(state)                           # continuing is now bit-identical

* observation: a float64 ``Box``, the task's observation entries flattened and
  concatenated in their (ordered) key order; ``info["observation_keys"]`` names the slices
  at reset;
* action: a float32 ``Box`` with the task's bounds;
* ``terminated`` is the task's own termination (discount 0); reaching the suite's time limit
  (1000 steps for most tasks) is ``truncated``.

Snapshots use ``physics.get_state(sig=mjSTATE_INTEGRATION)`` (the whole MuJoCo integration
state: qpos, qvel, act, controls, warm start, time, ...) and restore it with
``physics.set_state`` inside ``physics.reset_context()``, which recomputes the derived
quantities. The environment's step counter and the task's random state travel with it.
"""

from __future__ import annotations

import dataclasses
from . import gl

gl.preload_triton()  # before dm_control's renderer loads Mesa: see gl.preload_triton
gl.select_backend()  # before mujoco is imported

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium import spaces  # noqa: E402

_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


@dataclasses.dataclass(frozen=True)
class DMControlState:
    """Immutable snapshot taken by :meth:`DMControlEnv.get_sim_state`.

    Attributes:
        physics: MuJoCo integration state (``mj_getState`` with ``mjSTATE_INTEGRATION``).
        step_count: the dm_control environment's step counter (drives its time limit).
        reset_next_step: whether the dm_control environment ended its episode.
        task_rng: the task's ``RandomState.get_state()``.
        signature: identifies the task and model, so a state is never restored elsewhere.
    """

    physics: np.ndarray
    step_count: int
    reset_next_step: bool
    task_rng: tuple
    signature: tuple

    def equals(self, other: "DMControlState") -> bool:
        """Bit-exact comparison of two snapshots."""
        if not isinstance(other, DMControlState) or (self.signature, self.step_count, self.reset_next_step) != (
                other.signature, other.step_count, other.reset_next_step):
            return False
        if self.physics.shape != other.physics.shape or self.physics.tobytes() != other.physics.tobytes():
            return False
        (a_kind, a_keys, *a_rest), (b_kind, b_keys, *b_rest) = self.task_rng, other.task_rng
        return (a_kind, a_rest) == (b_kind, b_rest) and np.array_equal(a_keys, b_keys)


def suite_tasks() -> tuple[tuple[str, str], ...]:
    """Every ``(domain, task)`` of the installed dm_control suite."""
    from dm_control import suite

    return tuple(suite.ALL_TASKS)


class DMControlEnv(gym.Env):
    """A dm_control suite task behind the Gymnasium API.

    Args:
        domain: suite domain, e.g. ``"reacher"``, ``"cartpole"``.
        task: suite task of that domain, e.g. ``"easy"``, ``"swingup"``.
        render_mode: ``None`` or ``"rgb_array"`` (``render()`` returns the camera image).
        width, height: rendered image size.
        camera_id: the camera ``render`` uses.
        task_kwargs: passed to ``suite.load`` (e.g. ``{"time_limit": 10}``, in seconds).
        environment_kwargs: passed to ``suite.load`` (e.g. ``{"flat_observation": False}``).

    Raises:
        ValueError: an unknown domain/task pair (the message lists the suite's tasks).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, domain: str, task: str, render_mode: str | None = None, width: int = 240,
                 height: int = 240, camera_id: int = 0, task_kwargs: dict | None = None,
                 environment_kwargs: dict | None = None):
        from dm_control import suite

        if (domain, task) not in suite.ALL_TASKS:
            known = ", ".join(f"{d}-{t}" for d, t in suite.ALL_TASKS)
            raise ValueError(f"Unknown dm_control suite task {domain!r}/{task!r}; the suite has: {known}.")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}.")
        self.domain, self.task_name = domain, task
        self.render_mode, self.width, self.height, self.camera_id = render_mode, int(width), int(height), camera_id
        self.dm_env = suite.load(domain, task, task_kwargs=dict(task_kwargs or {}),
                                 environment_kwargs=dict(environment_kwargs or {}))
        self.physics = self.dm_env.physics
        obs_spec = self.dm_env.observation_spec()
        self.observation_keys = tuple(obs_spec)
        size = sum(int(np.prod(spec.shape)) for spec in obs_spec.values())
        self.observation_space = spaces.Box(-np.inf, np.inf, (size,), dtype=np.float64)
        act = self.dm_env.action_spec()
        self.action_space = spaces.Box(np.asarray(act.minimum, np.float32).reshape(act.shape),
                                       np.asarray(act.maximum, np.float32).reshape(act.shape), dtype=np.float32)
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / self.dm_env.control_timestep())))
        self._state_size = mujoco.mj_stateSize(self.physics.model.ptr, _STATE_SPEC)
        self._signature = (domain, task, self.physics.model.nq, self.physics.model.nv, self._state_size)

    def _flatten(self, observation) -> np.ndarray:
        return np.concatenate([np.asarray(observation[k], np.float64).ravel() for k in self.observation_keys])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.dm_env.task.random.seed(seed)  # the suite draws initial states from the task's RandomState
        time_step = self.dm_env.reset()
        return self._flatten(time_step.observation), {"observation_keys": self.observation_keys}

    def step(self, action):
        arr = np.asarray(action, dtype=np.float64)
        if arr.shape != self.action_space.shape or not np.all(np.isfinite(arr)):
            raise ValueError(f"{self.domain}-{self.task_name} needs a finite action of shape "
                             f"{self.action_space.shape}, got {np.asarray(action).tolist()!r}.")
        time_step = self.dm_env.step(np.clip(arr, self.action_space.low, self.action_space.high))
        terminated = bool(time_step.last() and time_step.discount == 0.0)
        truncated = bool(time_step.last() and not terminated)
        return self._flatten(time_step.observation), float(time_step.reward or 0.0), terminated, truncated, {}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self.physics.render(height=self.height, width=self.width, camera_id=self.camera_id)

    def close(self):
        self.dm_env.close()

    # ------------------------------------------------------------------ simulator state
    def get_sim_state(self) -> DMControlState:
        """Snapshot of the physics, the step counter and the task's random state."""
        physics = np.asarray(self.physics.get_state(sig=_STATE_SPEC), np.float64).copy()
        env = self.dm_env
        return DMControlState(physics, int(env._step_count), bool(env._reset_next_step),
                              env.task.random.get_state(), self._signature)

    def set_sim_state(self, state: DMControlState) -> None:
        """Restores a snapshot from :meth:`get_sim_state`; continuing is then bit-identical.

        Raises:
            TypeError: ``state`` is not a :class:`DMControlState`.
            ValueError: the snapshot comes from another task or model.
        """
        if not isinstance(state, DMControlState):
            raise TypeError(f"set_sim_state expects a DMControlState, got {type(state).__name__}.")
        if state.signature != self._signature:
            raise ValueError(f"DMControlState from {state.signature} cannot be restored into {self._signature}.")
        with self.physics.reset_context():  # recomputes positions, velocities and sensors on exit
            self.physics.set_state(state.physics, sig=_STATE_SPEC)
        self.dm_env._step_count = state.step_count
        self.dm_env._reset_next_step = state.reset_next_step
        self.dm_env.task.random.set_state(state.task_rng)
