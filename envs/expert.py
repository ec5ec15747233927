"""Scripted expert with privileged state: approach, descend, grasp, lift, carry, place, retreat.

It reads object poses and the controller target from the unwrapped env and emits
actions in the env's own action space, so its demonstrations are valid training data.
"""

from __future__ import annotations

import numpy as np

from . import robot
from .base import ACTION_HIGH, ACTION_LOW, DOWN

PHASES = ("approach", "descend", "grasp", "lift", "carry", "lower", "release", "retreat")
HOVER = 0.07  # m above the grasp / place height for approach and carry
GRASP_STEPS, RELEASE_STEPS = 3, 2


class ScriptedExpert:
    """A finite-state pick-and-place controller for the four WidowX tasks.

    Args:
        env: a WidowX task env (wrapped or not).
        noise: std of Gaussian noise added to the translation and rotation of each action,
            as a fraction of the action bound; > 0 gives diverse and sometimes failing demos.
        seed: seed of the noise generator.
        max_step: largest translation per control step (m). The arm lags its controller
            target, and that target is not observed, so fast moves make the
            demonstrations hard to imitate from images; slower moves keep the lag small.
    """

    privileged = True  # acts on the simulator's state, not on its observation (see policies.protocol)

    def __init__(self, env, noise: float = 0.0, seed: int | None = None, max_step: float = 0.02):
        if not (np.isfinite(noise) and noise >= 0):
            raise ValueError(f"noise must be a finite number >= 0, got {noise!r}.")
        if not (np.isfinite(max_step) and 0 < max_step <= ACTION_HIGH[0]):
            raise ValueError(f"max_step must be in (0, {ACTION_HIGH[0]}] m, got {max_step!r}.")
        self.max_step = float(max_step)
        self.env = env.unwrapped
        self.task = self.env.task
        self.noise = float(noise)
        self.rng = np.random.default_rng(seed)
        self.reset()

    def reset(self) -> None:
        self.phase, self.timer, self.grasp_yaw = 0, 0, None

    def __call__(self, obs=None) -> np.ndarray:
        return self.act(obs)

    def act(self, obs=None) -> np.ndarray:
        """Next action; ``obs`` is unused (the expert reads privileged state)."""
        env, task = self.env, self.task
        poses = env.object_poses()
        (src, src_mat), (tgt, _) = poses["source"], poses["target"]
        target_pos, target_mat, _ = env.controller_target()
        if self.grasp_yaw is None:
            self.grasp_yaw = self._grasp_yaw(src_mat)
        grasp_z = src[2] + task.grasp_height
        place_z = tgt[2] + task.target_top + task.place_height
        name = PHASES[min(self.phase, len(PHASES) - 1)]
        gripper = 1.0 if name in ("approach", "descend", "release", "retreat") else -1.0
        goal = {
            "approach": np.array([src[0], src[1], grasp_z + HOVER]),
            "descend": np.array([src[0], src[1], grasp_z]),
            "grasp": target_pos,
            "lift": np.array([target_pos[0], target_pos[1], place_z + HOVER]),
            "carry": np.array([tgt[0], tgt[1], place_z + HOVER]),
            "lower": np.array([tgt[0], tgt[1], place_z]),
            "release": target_pos,
            "retreat": np.array([target_pos[0], target_pos[1], place_z + HOVER]),
        }[name]
        delta = goal - target_pos
        distance = np.linalg.norm(delta)
        if distance > self.max_step:
            delta = delta * (self.max_step / distance)
        reached = distance < (0.004 if name == "descend" else 0.01)
        if name in ("grasp", "release"):
            self.timer += 1
            reached = self.timer >= (GRASP_STEPS if name == "grasp" else RELEASE_STEPS)
        if reached:
            self.phase, self.timer = self.phase + 1, 0
        rot = robot.mat_to_euler(robot.euler_to_mat((0, 0, self.grasp_yaw)) @ DOWN @ target_mat.T)
        action = np.concatenate([delta, rot, [gripper]])
        if self.noise > 0:
            action[:6] += self.rng.normal(0, self.noise, 6) * ACTION_HIGH[:6]
        return np.clip(action, ACTION_LOW, ACTION_HIGH).astype(np.float32)

    @staticmethod
    def _grasp_yaw(mat) -> float:
        """Yaw that closes the fingers across the source's long (x) axis, within +-pi/2."""
        yaw = np.arctan2(mat[1, 0], mat[0, 0])
        return float((yaw + np.pi / 2) % np.pi - np.pi / 2)
