"""Simulator snapshots of any MuJoCo env: what EnvSim needs to roll candidates out in copies.

:func:`snapshots_for` picks how to snapshot an env (its ``unwrapped`` base):

* an env with its own ``get_sim_state()`` / ``set_sim_state(s)`` (the WidowX tasks,
  :class:`~sitcom_gym.envs.dmc.DMControlEnv` for the dm_control suite) is used as is;
* a Gymnasium ``MujocoEnv`` (``Reacher-v5``, ``Hopper-v5``, ...) gets a
  :class:`MujocoEnvState`: the MuJoCo integration state (``mj_getState`` with
  ``mjSTATE_INTEGRATION``), the derived quantities an env may read before it steps
  (``Ant-v5`` reads its torso position before ``do_simulation``), and the env's own Python
  state: its RNG and every plain-data attribute (counters, goals, arrays).

Any other env raises a ``TypeError`` that names what is missing. Continuing from a restored
snapshot is bit-identical (``tests/planning/test_snapshots.py``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

# Derived MjData fields (functions of the state, recomputed by every mj_step) that Gymnasium
# envs read between steps; restoring them makes the env's first reads after a restore match.
DERIVED_FIELDS = ("xpos", "xquat", "xmat", "xipos", "ximat", "geom_xpos", "geom_xmat", "site_xpos", "site_xmat",
                  "subtree_com", "cinert", "cvel", "cacc", "cfrc_int", "cfrc_ext", "qfrc_actuator",
                  "actuator_force", "sensordata")
_PLAIN = (bool, int, float, complex, str, bytes, type(None), np.generic)


@dataclasses.dataclass(frozen=True)
class MujocoEnvState:
    """Snapshot of a Gymnasium ``MujocoEnv``.

    Attributes:
        physics: ``mj_getState(model, data, mjSTATE_INTEGRATION)``.
        derived: copies of the :data:`DERIVED_FIELDS` of ``data``.
        attributes: the env's plain-data attributes (numbers, strings, arrays, and lists,
            tuples or dicts of them), copied.
        rng: ``np_random.bit_generator.state`` (``None`` before the env was seeded).
    """

    physics: np.ndarray
    derived: dict[str, np.ndarray]
    attributes: dict[str, Any]
    rng: dict | None

    def equals(self, other: "MujocoEnvState") -> bool:
        """Bit-exact comparison of two snapshots."""
        from sitcom_gym.envs.sim_state import _deep_equal

        return (isinstance(other, MujocoEnvState) and self.physics.tobytes() == other.physics.tobytes()
                and _deep_equal(self.derived, other.derived) and _deep_equal(self.attributes, other.attributes)
                and self.rng == other.rng)


class OwnSnapshots:
    """Snapshots through the env's own ``get_sim_state`` / ``set_sim_state``."""

    def get(self, env):
        return env.get_sim_state()

    def set(self, env, state) -> None:
        env.set_sim_state(state)

    def idle_actions(self, env, actions: np.ndarray) -> np.ndarray:
        """What a finished rollout records for its remaining steps (the env's idea of 'stay put', or zeros)."""
        idle = getattr(env, "idle_actions", None)
        return idle(actions) if callable(idle) else np.zeros_like(actions)


class MujocoEnvSnapshots(OwnSnapshots):
    """Snapshots of a Gymnasium ``MujocoEnv`` (``model``/``data`` plus its own Python state)."""

    def __init__(self, env):
        import mujoco

        self._mujoco = mujoco
        self._spec = mujoco.mjtState.mjSTATE_INTEGRATION
        self._size = mujoco.mj_stateSize(env.model, self._spec)
        self._derived = tuple(f for f in DERIVED_FIELDS if np.size(getattr(env.data, f, ())) > 0)
        self._kinds: dict[str, bool] = {}  # attribute name -> plain data (captured) or not

    def get(self, env) -> MujocoEnvState:
        physics = np.empty(self._size)
        self._mujoco.mj_getState(env.model, env.data, physics, self._spec)
        derived = {f: getattr(env.data, f).copy() for f in self._derived}
        attributes = {k: _copy_plain(v) for k, v in vars(env).items() if self._plain(k, v)}
        rng = env._np_random.bit_generator.state if getattr(env, "_np_random", None) is not None else None
        return MujocoEnvState(physics, derived, attributes, rng)

    def set(self, env, state: MujocoEnvState) -> None:
        if not isinstance(state, MujocoEnvState) or state.physics.shape != (self._size,):
            raise TypeError(f"Cannot restore {type(state).__name__} into {type(env).__name__}: "
                            f"expected a MujocoEnvState of this env.")
        self._mujoco.mj_setState(env.model, env.data, state.physics, self._spec)
        for field, value in state.derived.items():
            getattr(env.data, field)[...] = value
        for key, value in state.attributes.items():
            setattr(env, key, _copy_plain(value))  # a fresh copy: the snapshot may be restored again
        if state.rng is not None:
            env.np_random.bit_generator.state = state.rng


    def _plain(self, key: str, value) -> bool:
        kind = self._kinds.get(key)
        if kind is None:  # classified once per attribute name (an env does not change an attribute's type)
            kind = self._kinds[key] = _is_plain(value)
        return kind


def _copy_plain(value):
    """A copy of plain data that shares its immutable parts."""
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, list):
        return [_copy_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _copy_plain(v) for k, v in value.items()}
    if isinstance(value, tuple) and not all(isinstance(v, _PLAIN) for v in value):
        return tuple(_copy_plain(v) for v in value)
    return value


def _is_plain(value, depth: int = 0) -> bool:
    """Numbers, strings, arrays and small containers of them: state an env may change while stepping."""
    if isinstance(value, _PLAIN):
        return True
    if isinstance(value, np.ndarray):
        return value.dtype != object
    if depth < 3 and isinstance(value, (list, tuple)):
        return all(_is_plain(v, depth + 1) for v in value)
    if depth < 3 and isinstance(value, dict):
        return all(isinstance(k, _PLAIN) and _is_plain(v, depth + 1) for k, v in value.items())
    return False


def snapshots_for(env):
    """How to snapshot ``env`` (its ``unwrapped`` base) for EnvSim planning.

    Raises:
        TypeError: the env offers no way to save and restore its simulator; the message names
            what is missing.
    """
    base = getattr(env, "unwrapped", env)
    if callable(getattr(base, "get_sim_state", None)) and callable(getattr(base, "set_sim_state", None)):
        return OwnSnapshots()
    try:
        from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
    except ImportError:  # gymnasium without its MuJoCo extra
        MujocoEnv = ()
    if MujocoEnv and isinstance(base, MujocoEnv):
        return MujocoEnvSnapshots(base)
    lacks = [m for m in ("get_sim_state", "set_sim_state") if not callable(getattr(base, m, None))]
    raise TypeError(
        f"EnvSim planning needs simulator snapshots, and {type(base).__name__} offers none: it lacks "
        f"{'/'.join(lacks)} and is not a Gymnasium MujocoEnv (model/data) nor a dm_control suite task "
        f"(wrap those in sitcom_gym.envs.dmc.DMControlEnv). Give the env get_sim_state()/set_sim_state(state) "
        f"methods, or plan with planner='world_model'.")
