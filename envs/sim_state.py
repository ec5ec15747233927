"""A snapshot of everything a WidowX env needs to continue an episode identically."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np


@dataclasses.dataclass(frozen=True)
class SimState:
    """Immutable snapshot taken by ``WidowXEnv.get_sim_state``.

    Attributes:
        physics: MuJoCo integration state (``mj_getState`` with ``mjSTATE_INTEGRATION``:
            time, qpos, qvel, act, warm start, ctrl, mocap poses, ...).
        episode: the task-side Python state that MuJoCo does not hold (controller target,
            grasp counters, step count, initial object positions, camera pose). Its entries
            are immutable (read-only arrays, numbers), so snapshots may share them.
        rng: ``np_random.bit_generator.state`` of the env.
        model_signature: identifies the compiled scene, so a state is never restored
            into an env with a different task or domain.
    """

    physics: np.ndarray
    episode: dict[str, Any]
    rng: dict[str, Any]
    model_signature: tuple

    def equals(self, other: "SimState") -> bool:
        """Bit-exact comparison of two snapshots (physics, episode state and RNG)."""
        if not isinstance(other, SimState) or self.model_signature != other.model_signature:
            return False
        if self.physics.shape != other.physics.shape or not np.array_equal(
                self.physics.view(np.uint64), other.physics.view(np.uint64)):
            return False
        return _deep_equal(self.episode, other.episode) and self.rng == other.rng


def _deep_equal(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_deep_equal(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(_deep_equal(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b
