"""The WidowX 250 arm: loading it from MuJoCo Menagerie and driving it by end-effector pose.

The arm model comes from the ``mujoco-menagerie`` package. Offline, that package
loads the local copy named by ``MENAGERIE_ROOT`` (the folder that contains
``trossen_wx250s/``); online it downloads and caches the model on first use.
"""

from __future__ import annotations

import mujoco
import numpy as np

MENAGERIE_NAME = "trossen_wx250s"
ARM_JOINTS = ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate")
FINGER_JOINT = "left_finger"
FINGER_BODIES = ("wx250s/left_finger_link", "wx250s/right_finger_link")
# Finger slide range (m) of the Menagerie model: 0.015 = closed, 0.037 = open.
FINGER_CLOSED, FINGER_OPEN = 0.015, 0.037
EE_SITE = "ee"
# Point between the finger pads, in the gripper link's frame.
EE_OFFSET = (0.108, 0.0, 0.0)


def load_arm_spec() -> mujoco.MjSpec:
    """Returns the Menagerie WidowX 250 as an editable spec, with gravity compensation.

    Raises:
        FileNotFoundError: the model is neither under ``MENAGERIE_ROOT`` nor downloadable.
    """
    import mujoco_menagerie

    try:
        spec = mujoco_menagerie.get(MENAGERIE_NAME).spec("wx250s")
    except Exception as err:  # the package raises several error types (missing root, download)
        raise FileNotFoundError(
            f"Cannot load the WidowX 250 model {MENAGERIE_NAME!r} from MuJoCo Menagerie ({err}). "
            "Offline, set MENAGERIE_ROOT to the folder that contains 'trossen_wx250s/' "
            "(e.g. export MENAGERIE_ROOT=../shared/menagerie); online, `python -m mujoco_menagerie` "
            "can prefetch it."
        ) from err
    # Without gravity compensation the position servos sag ~17 mm and grasps slip.
    for body in spec.bodies:
        if body.name.startswith("wx250s/"):
            body.gravcomp = 1.0
    spec.body("wx250s/gripper_link").add_site(name=EE_SITE, pos=list(EE_OFFSET), size=[0.004, 0, 0],
                                               group=4)
    return spec


def look_at_quat(pos, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Quaternion of a MuJoCo camera at ``pos`` looking at ``target`` (cameras look along -z)."""
    forward = np.asarray(target, float) - np.asarray(pos, float)
    forward /= np.linalg.norm(forward)
    x_axis = np.cross(forward, up)
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(-forward, x_axis)
    mat = np.stack([x_axis, y_axis, -forward], axis=1)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, mat.ravel())
    return quat


def euler_to_mat(rpy) -> np.ndarray:
    """Rotation matrix of extrinsic x-y-z (roll, pitch, yaw) angles: Rz @ Ry @ Rx."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def mat_to_euler(mat) -> np.ndarray:
    """Inverse of :func:`euler_to_mat` (roll, pitch, yaw)."""
    mat = np.asarray(mat).reshape(3, 3)
    pitch = np.arcsin(np.clip(-mat[2, 0], -1.0, 1.0))
    roll = np.arctan2(mat[2, 1], mat[2, 2])
    yaw = np.arctan2(mat[1, 0], mat[0, 0])
    return np.array([roll, pitch, yaw])


def rotation_error(target_mat, current_mat) -> np.ndarray:
    """Axis-angle vector (world frame) that rotates ``current_mat`` onto ``target_mat``."""
    err_mat = np.asarray(target_mat).reshape(3, 3) @ np.asarray(current_mat).reshape(3, 3).T
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, err_mat.ravel())
    vel = np.zeros(3)
    mujoco.mju_quat2Vel(vel, quat, 1.0)
    return vel


class ArmKinematics:
    """Damped-least-squares inverse kinematics of the end-effector site.

    Works on a private scratch ``MjData`` so solving never touches the simulation.
    """

    def __init__(self, model: mujoco.MjModel, damping: float = 0.05, iterations: int = 15):
        self.model = model
        self.data = mujoco.MjData(model)
        self.damping = damping
        self.iterations = iterations
        joints = [model.joint(name) for name in ARM_JOINTS]
        self.qpos_adr = np.array([j.qposadr[0] for j in joints])
        self.dof_adr = np.array([j.dofadr[0] for j in joints])
        self.lower = np.array([j.range[0] for j in joints])
        self.upper = np.array([j.range[1] for j in joints])
        self.site_id = model.site(EE_SITE).id
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    def forward(self, arm_qpos) -> tuple[np.ndarray, np.ndarray]:
        """End-effector position and rotation matrix for the given arm joint angles."""
        self.data.qpos[self.qpos_adr] = arm_qpos
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.site_id].copy(), self.data.site_xmat[self.site_id].reshape(3, 3).copy()

    def solve(self, arm_qpos, target_pos, target_mat) -> np.ndarray:
        """Joint angles near ``arm_qpos`` that put the site at the target pose."""
        q = np.array(arm_qpos, dtype=float)
        eye = np.eye(6) * self.damping**2
        for _ in range(self.iterations):
            pos, mat = self.forward(q)
            err = np.concatenate([target_pos - pos, rotation_error(target_mat, mat)])
            if np.max(np.abs(err)) < 1e-4:
                break
            mujoco.mj_comPos(self.model, self.data)
            mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site_id)
            jac = np.vstack([self._jacp[:, self.dof_adr], self._jacr[:, self.dof_adr]])
            dq = jac.T @ np.linalg.solve(jac @ jac.T + eye, err)
            q = np.clip(q + dq, self.lower, self.upper)
        return q


def gripper_to_finger(command: float) -> float:
    """Maps a gripper command in [-1, 1] (-1 closed, +1 open) to the finger slide target (m)."""
    return FINGER_CLOSED + (np.clip(command, -1.0, 1.0) + 1.0) * 0.5 * (FINGER_OPEN - FINGER_CLOSED)
