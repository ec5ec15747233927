"""Draws the WidowX arm alone at a proprio state, as the task camera would see it.

A world model that reads the arm painted at the state it predicts (``ConvFiLMConfig.arm_input``,
the shipped world model) needs only what a robot owner has: the arm's kinematic model and the
calibrated camera. The painter builds the arm on the bare table with the domain's camera and
lights (no task objects, no simulator state), solves inverse kinematics for the end-effector pose
of each state, sets the finger opening and renders one frame; the arm's pixels are those that
differ from the bare table's render. Nothing here steps physics or reads a task env.
"""

from __future__ import annotations

import numpy as np

from . import robot
from .base import DOWN, READY_POS, mujoco  # base picks the GL backend before mujoco loads
from .scene import CAMERA, get_domain, new_scene

ARM_VISUAL_GROUP = 2  # the Menagerie model's visual geoms (3: collision, hidden)
_IK_ITERATIONS = 60  # from the ready pose; ~10 suffice within a step's reach, far poses need more


class ArmPainter:
    """Renders the arm, and only the arm, at batches of proprio states.

    Args:
        domain: visual domain whose camera, lights and table colours are used ("sim").
        image_size: square frame size in pixels.

    The arm pixels match the task env's render exactly (same model, camera and lights,
    no shadows or anti-aliasing), except where a task object would hide part of the arm.
    The camera is the domain's home pose: the per-episode jitter of the "bridge" domain
    is not reproduced. One render per state.
    """

    def __init__(self, domain: str = "sim", image_size: int = 64):
        if int(image_size) <= 0:
            raise ValueError(f"image_size must be positive, got {image_size!r}.")
        self.image_size = int(image_size)
        self.domain = get_domain(domain)
        self.model = new_scene(self.domain, (self.image_size, self.image_size)).compile()
        self.data = mujoco.MjData(self.model)
        self.kinematics = robot.ArmKinematics(self.model, iterations=_IK_ITERATIONS)
        self._fingers = [self.model.joint(name).qposadr[0] for name in (robot.FINGER_JOINT, "right_finger")]
        home = self.model.key("home").qpos[self.kinematics.qpos_adr]
        self._ready_q = self.kinematics.solve(home, READY_POS, DOWN)
        self._renderer = None
        self._table = None  # the bare table (arm hidden): a pixel that differs from it shows the arm

    def joint_angles(self, state) -> np.ndarray:
        """Arm joint angles (6,) that put the end effector at the pose of a (7,) proprio state."""
        state = np.asarray(state, dtype=float)
        target_mat = robot.euler_to_mat(state[3:6]) @ DOWN
        return self.kinematics.solve(self._ready_q, state[:3], target_mat)

    def paint(self, states) -> tuple[np.ndarray, np.ndarray]:
        """The arm at each state.

        Args:
            states: ``(B, 7)`` proprio states ``[x, y, z, roll, pitch, yaw, opening]``.

        Returns:
            ``(rgb uint8 (B, H, W, 3), mask bool (B, H, W))``: the rendered frame (arm on the
            bare table) and which of its pixels show the arm.
        """
        states = np.asarray(states, dtype=float)
        if states.ndim != 2 or states.shape[1] != 7 or not np.isfinite(states).all():
            raise ValueError(f"states must be a finite (B, 7) array, got shape {states.shape}.")
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.image_size, self.image_size)
            hide_arm = mujoco.MjvOption()
            hide_arm.geomgroup[ARM_VISUAL_GROUP] = 0
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_camlight(self.model, self.data)
            self._renderer.update_scene(self.data, camera=CAMERA, scene_option=hide_arm)
            self._table = self._renderer.render().copy()
        s = self.image_size
        rgb = np.empty((len(states), s, s, 3), np.uint8)
        mask = np.empty((len(states), s, s), bool)
        span = robot.FINGER_OPEN - robot.FINGER_CLOSED
        for i, state in enumerate(states):
            self.data.qpos[self.kinematics.qpos_adr] = self.joint_angles(state)
            self.data.qpos[self._fingers] = robot.FINGER_CLOSED + np.clip(state[6], 0.0, 1.0) * span
            mujoco.mj_kinematics(self.model, self.data)
            mujoco.mj_camlight(self.model, self.data)  # camera poses are not part of mj_kinematics
            self._renderer.update_scene(self.data, camera=CAMERA)
            rgb[i] = self._renderer.render()
        np.any(rgb != self._table, axis=-1, out=mask)
        return rgb, mask

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
