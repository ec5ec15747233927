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
        target_pos, target_mat, _ = env.controller_target()
        if self.grasp_yaw is None:
            self.grasp_yaw = self._grasp_yaw(poses["source"][1])
        name = PHASES[min(self.phase, len(PHASES) - 1)]
        goal, distance = self._goal(name, poses, target_pos)
        reached = distance < (0.004 if name == "descend" else 0.01)
        if name in ("grasp", "release"):
            self.timer += 1
            reached = self.timer >= (GRASP_STEPS if name == "grasp" else RELEASE_STEPS)
        if reached:
            self.phase, self.timer = self.phase + 1, 0
        return self._action(name, goal, target_pos, target_mat, self.grasp_yaw)

    def _heights(self, poses) -> tuple[float, float]:
        """The end effector's grasp height and release height (m)."""
        task = self.task
        return poses["source"][0][2] + task.grasp_height, poses["target"][0][2] + task.target_top + task.place_height

    def _goal(self, name: str, poses, target_pos) -> tuple[np.ndarray, float]:
        """The controller target's goal in phase ``name`` and its distance from it."""
        (src, _), (tgt, _) = poses["source"], poses["target"]
        grasp_z, place_z = self._heights(poses)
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
        return goal, float(np.linalg.norm(goal - target_pos))

    def _action(self, name: str, goal, target_pos, target_mat, yaw: float | None) -> np.ndarray:
        """The action that moves the controller target towards ``goal`` (at most ``max_step``), turns the
        gripper to ``yaw`` (None: holds its orientation) and sets the gripper of phase ``name``."""
        gripper = 1.0 if name in ("approach", "descend", "release", "retreat") else -1.0
        delta = goal - target_pos
        distance = np.linalg.norm(delta)
        if distance > self.max_step:
            delta = delta * (self.max_step / distance)
        rot = (np.zeros(3) if yaw is None else
               robot.mat_to_euler(robot.euler_to_mat((0, 0, yaw)) @ DOWN @ target_mat.T))
        action = np.concatenate([delta, rot, [gripper]])
        if self.noise > 0:
            action[:6] += self.rng.normal(0, self.noise, 6) * ACTION_HIGH[:6]
        return np.clip(action, ACTION_LOW, ACTION_HIGH).astype(np.float32)

    @staticmethod
    def _grasp_yaw(mat) -> float:
        """Yaw that closes the fingers across the source's long (x) axis, within +-pi/2."""
        yaw = np.arctan2(mat[1, 0], mat[0, 0])
        return float((yaw + np.pi / 2) % np.pi - np.pi / 2)


class StateFeedbackExpert(ScriptedExpert):
    """The scripted expert with its phase read from the simulator state at every call, not from its history.

    It labels any state, including those a learned policy reaches and the demonstrations never show
    (a dropped object, a gripper beside the source, a half-open grasp), which is what DAgger's relabelling
    needs. Its goals, step sizes and gripper commands are those of :class:`ScriptedExpert`, so its labels
    follow the demonstrations' conventions. The phase, from the source's grasp and position:

    - on the target and not grasped: ``retreat`` (rise with the gripper open);
    - grasped for fewer than the expert's grasp steps, low at the source: ``grasp`` (keep closing);
    - grasped, above the target within ``ALIGNED`` in xy: ``lower``, then ``release`` at the release height;
    - grasped elsewhere: ``lift`` below the carry height, then ``carry``;
    - not grasped, the gripper commanded closed and not yet shut on nothing: ``grasp``;
    - not grasped otherwise: ``descend`` once above the source within ``ALIGNED``, ``grasp`` at the
      grasp height, ``approach`` before.
    """

    ALIGNED = 0.01  # m in xy: above the source / the target
    AT_GRASP, AT_RELEASE = 0.004, 0.01  # m: at the grasp / release height (the expert's arrival tests)
    SHUT = 0.05  # gripper opening (0 closed .. 1 open) below which a closed gripper holds nothing

    def act(self, obs=None) -> np.ndarray:
        """Next action for the current simulator state; ``obs`` is unused."""
        env = self.env
        poses = env.object_poses()
        target_pos, target_mat, gripper_command = env.controller_target()
        measured, grasp_steps = env.measurements()
        name = self.phase_of(poses, target_pos, gripper_command, measured, grasp_steps, env.proprio_state()[6])
        goal, _ = self._goal(name, poses, target_pos)
        yaw = None if measured.is_grasped or name in ("release", "retreat") else self._grasp_yaw(poses["source"][1])
        return self._action(name, goal, target_pos, target_mat, yaw)

    def phase_of(self, poses, target_pos, gripper_command: float, measured, grasp_steps: int,
                 opening: float) -> str:
        """The phase of a state: what the expert does next there."""
        (src, _), (tgt, _) = poses["source"], poses["target"]
        grasp_z, place_z = self._heights(poses)
        if not measured.is_grasped and self.task.is_on_target(measured):
            return "retreat"
        if measured.is_grasped:
            if grasp_steps < GRASP_STEPS and target_pos[2] < grasp_z + self.AT_GRASP + 0.01:
                return "grasp"
            if np.linalg.norm(target_pos[:2] - tgt[:2]) < self.ALIGNED:
                return "release" if target_pos[2] < place_z + self.AT_RELEASE else "lower"
            return "lift" if target_pos[2] < place_z + HOVER - self.ALIGNED else "carry"
        if gripper_command < 0 and opening > self.SHUT:
            return "grasp"
        if np.linalg.norm(target_pos[:2] - src[:2]) < self.ALIGNED:
            return "grasp" if target_pos[2] < grasp_z + self.AT_GRASP else "descend"
        return "approach"
