"""The WidowX 250 tabletop env shared by the four tasks (SimplerEnv "Bridge" conventions).

Control runs at 5 Hz over 500 Hz physics: each ``step`` moves a held end-effector
target pose by the action's delta, solves inverse kinematics for the arm's position
servos, and integrates 100 physics steps.

What a real robot also has comes through the observation and :meth:`WidowXEnv.robot_feedback`
(the controller's report of its last command and target). Everything else is the simulator's
privileged state; :meth:`WidowXEnv.sealed` makes every read of it raise
:class:`SimulatorSealedError` (world-model planning runs sealed, as it would on a real robot).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import string

from . import gl

gl.preload_triton()  # before Mesa's LLVM: see gl.preload_triton
gl.select_backend()  # before mujoco is imported
gl.rebind_mujoco()  # or, if another library imported it first, rebind its GL context class

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from gymnasium import spaces  # noqa: E402

from sitcom_gym.catalog import ACTION_DIM, MAX_ROTATION, MAX_TRANSLATION, STATE_DIM  # noqa: E402

from . import robot  # noqa: E402
from .scene import CAMERA, TABLE_TOP_Z, WORKSPACE_HIGH, WORKSPACE_LOW, get_domain, new_scene
from .sim_state import SimState
from .task import Measurements, load_task, yaw_quat

CONTROL_HZ = 5
PHYSICS_HZ = 500
ACTION_LOW = np.array([-MAX_TRANSLATION] * 3 + [-MAX_ROTATION] * 3 + [-1.0], dtype=np.float32)
ACTION_HIGH = -ACTION_LOW
READY_POS = np.array([0.25, 0.0, 0.16])
DOWN = robot.euler_to_mat((0.0, np.pi / 2, 0.0))  # gripper x axis pointing at the table
CONSECUTIVE_GRASP_STEPS = 5
SETTLE_STEPS = 150
# Lowercase letters, digits, space and punctuation: Text's default charset has no space.
INSTRUCTION_CHARSET = string.ascii_lowercase + string.ascii_uppercase + string.digits + " .,;:'-_!?()/"
_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
# What each privileged accessor reads or does, for the message of a sealed read.
PRIVILEGED_ACCESSORS = {
    "get_sim_state": "reads the sim state", "set_sim_state": "writes the sim state",
    "object_poses": "reads the object poses", "controller_target": "reads the controller target from the simulator",
    "model": "reads the physics model", "data": "reads the physics data",
    "observation": "renders the simulator's current state", "reset": "resets the simulator",
    "step": "steps the simulator", "advance": "steps the simulator",
    "measurements": "reads the scene's geometry and grasp",
}


class SimulatorSealedError(PermissionError):
    """A privileged accessor of a :class:`WidowXEnv` was used while the env is sealed (:meth:`WidowXEnv.sealed`)."""


@dataclasses.dataclass(frozen=True)
class RobotFeedback:
    """What the arm's own controller reports, as a real robot's does (:meth:`WidowXEnv.robot_feedback`).

    Attributes:
        last_action: (7,) float32 the last action the arm was stepped with (as sent, before clipping),
            or ``None`` before the episode's first step.
        last_action_state: (7,) float32 the proprio state that action was taken in, or ``None``.
        target_position: (3,) float32 where the controller holds the end effector now (its commanded
            position, the start pose moved by every action's clipped translation).
    """

    last_action: np.ndarray | None
    last_action_state: np.ndarray | None
    target_position: np.ndarray


def _image_size(value) -> tuple[int, int]:
    if isinstance(value, (int, np.integer)):
        size = (value, value)
    elif isinstance(value, (tuple, list, np.ndarray)):
        size = tuple(value)
    else:  # floats, None, strings, bytes (whose items would be ints)
        size = ()
    if len(size) != 2 or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and 16 <= v <= 1024
                                 for v in size):
        raise ValueError(f"image_size must be an int or (height, width) of ints in [16, 1024], got {value!r}.")
    return int(size[0]), int(size[1])


def _privileged(method):
    """Makes ``method`` raise :class:`SimulatorSealedError` while its env is sealed."""
    name = method.__name__

    @functools.wraps(method)
    def guarded(self, *args, **kwargs):
        if self._seal is not None:
            self._refuse(name)
        return method(self, *args, **kwargs)

    return guarded


def _flag(name: str, value) -> bool:
    """A boolean argument; strings such as "no" are refused rather than read as True."""
    if isinstance(value, (bool, np.bool_)) or (isinstance(value, (int, np.integer)) and value in (0, 1)):
        return bool(value)
    raise TypeError(f"{name} must be a bool, got {value!r}.")


class WidowXEnv(gym.Env):
    """A WidowX 250 arm on a table with one of the four Bridge tasks.

    Action (7-D float32): ``[dx, dy, dz, droll, dpitch, dyaw, gripper]``. The first six
    are an end-effector delta pose in the robot base frame (metres, bounded by
    +-0.05; radians of extrinsic x-y-z rotation, bounded by +-0.25), applied to the held
    target pose. ``gripper`` is absolute in [-1, 1]: -1 closed, +1 open. Out-of-bound
    values are clipped; wrong shape, non-numeric dtype, NaN or inf raise ``ValueError``.

    Observation (Dict): ``image`` (H, W, 3) uint8 from the fixed camera; ``instruction``
    text; ``state`` float32 ``[x, y, z, roll, pitch, yaw, gripper_opening]`` of the end
    effector in the base frame (angles relative to the gripper-down ready orientation),
    with the opening in [0, 1] (1 = fully open).

    Sealing: inside ``with env.sealed(reason):`` the privileged accessors (``get_sim_state``,
    ``set_sim_state``, ``object_poses``, ``controller_target``, ``model``, ``data``,
    ``observation``, ``reset``, ``step``, ``advance``; :data:`PRIVILEGED_ACCESSORS`) raise
    :class:`SimulatorSealedError` naming the read; ``robot_feedback``, ``proprio_state``,
    ``render`` and the spaces stay readable. ``with env.unsealed(reason):`` is the declared
    exception (the oracle's scoring replay).

    ``info`` every step: ``is_success`` (source on target now; an episode's success is
    read at its final step), ``is_grasped``, ``consecutive_grasp``, ``partial_success``
    (grasped at some point), ``moved_correct_obj``, ``gripper_object_distance``,
    ``object_target_distance``, ``ee_pos``, ``source_pos``, ``target_pos`` and
    ``reward_terms``. The reward is the sum of the reward terms.

    Args:
        task: task module name (see :func:`sitcom_gym.envs.task.task_names`).
        domain: ``"sim"`` (evaluation look) or ``"bridge"`` (BridgeV2 stand-in look).
        image_size: int or (height, width) of the camera image, default 128.
        terminate_on_success: end the episode as soon as the source is on target.
        shadows: render shadows (about 10x slower on CPUs).
        antialias: 4x multisample anti-aliasing (about 2x slower rendering on CPUs).
        render_mode: only ``"rgb_array"`` (the camera image).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": CONTROL_HZ}

    def __init__(self, task: str, domain: str = "sim", image_size=128, terminate_on_success: bool = False,
                 shadows: bool = False, antialias: bool = False, render_mode: str | None = "rgb_array"):
        self.task = load_task(task)
        self.domain = get_domain(domain)
        self.image_size = _image_size(image_size)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}.")
        self.render_mode = render_mode
        self.terminate_on_success = _flag("terminate_on_success", terminate_on_success)

        spec = new_scene(self.domain, self.image_size, shadows=_flag("shadows", shadows),
                         antialias=_flag("antialias", antialias))
        self.task.build(spec.worldbody)
        self._model = spec.compile()
        self._data = mujoco.MjData(self._model)
        self.kinematics = robot.ArmKinematics(self._model)
        self._substeps = PHYSICS_HZ // CONTROL_HZ
        self._renderer = None
        self._camera_id = self._model.camera(CAMERA).id
        self._camera_home = (self._model.cam_pos[self._camera_id].copy(), self._model.cam_quat[self._camera_id].copy())
        self._index_bodies()
        self._ready_qpos = self.kinematics.solve(self._model.key("home").qpos[self.kinematics.qpos_adr],
                                                 READY_POS, DOWN)
        self._state_size = mujoco.mj_stateSize(self._model, _STATE_SPEC)
        self._signature = (self.task.name, self.domain.name, self._model.nq, self._model.nv, self._state_size)

        self.action_space = spaces.Box(ACTION_LOW, ACTION_HIGH, dtype=np.float32)
        self.observation_space = spaces.Dict({
            "image": spaces.Box(0, 255, (*self.image_size, 3), dtype=np.uint8),
            "instruction": spaces.Text(max_length=128, min_length=1, charset=INSTRUCTION_CHARSET),
            "state": spaces.Box(-np.inf, np.inf, (STATE_DIM,), dtype=np.float32),
        })
        self._episode: dict = {}
        self._stale = False
        self._seal: str | None = None  # why the env is sealed, or None

    # ------------------------------------------------------------------ sealing
    @contextlib.contextmanager
    def sealed(self, reason: str):
        """Inside this block every privileged accessor raises :class:`SimulatorSealedError`.

        Args:
            reason: what is sealed off, for the error (e.g. ``"world-model planning"``).

        Nested blocks restore the outer state on exit.
        """
        previous, self._seal = self._seal, _reason(reason)
        try:
            yield self
        finally:
            self._seal = previous

    @contextlib.contextmanager
    def unsealed(self, reason: str):
        """A declared privileged block inside a sealed one (the oracle's scoring replay).

        Args:
            reason: what needs the simulator here, so that each exception is named where it is made.
        """
        _reason(reason)
        previous, self._seal = self._seal, None
        try:
            yield self
        finally:
            self._seal = previous

    @property
    def is_sealed(self) -> bool:
        """Whether the privileged accessors raise now."""
        return self._seal is not None

    def _refuse(self, name: str):
        raise SimulatorSealedError(
            f"env.{name} {PRIVILEGED_ACCESSORS[name]}, but the real env is sealed for {self._seal}. A planner that "
            f"imagines reads only what a real robot has: its observation and robot_feedback() (last action, proprio "
            f"state, controller target). A policy that reads the simulator (such as a function calling the scripted "
            f"expert) cannot propose for it; plan with planner='envsim' instead.")

    @property
    def model(self) -> mujoco.MjModel:
        """The MuJoCo model (privileged: raises while sealed)."""
        if self._seal is not None:
            self._refuse("model")
        return self._model

    @property
    def data(self) -> mujoco.MjData:
        """The MuJoCo data (privileged: raises while sealed)."""
        if self._seal is not None:
            self._refuse("data")
        return self._data

    # ------------------------------------------------------------------ geometry queries
    def _index_bodies(self):
        m = self._model
        self._arm_bodies = {i for i in range(m.nbody) if m.body(i).name.startswith("wx250s/")}
        self._finger_bodies = [m.body(n).id for n in robot.FINGER_BODIES]
        self._source_id = m.body(self.task.source).id
        self._target_id = m.body(self.task.target).id
        self._movable = [i for i in range(m.nbody)
                         if m.body_jntnum[i] == 1 and m.jnt_type[m.body_jntadr[i]] == mujoco.mjtJoint.mjJNT_FREE]
        self._free_qpos = {i: m.jnt_qposadr[m.body_jntadr[i]] for i in self._movable}
        self._finger_qpos = m.joint(robot.FINGER_JOINT).qposadr[0]
        self._gripper_actuator = m.actuator("gripper").id
        self._arm_actuators = np.array([m.actuator(n).id for n in robot.ARM_JOINTS])

    def _contacts_of(self, body_id: int) -> set[int]:
        """Bodies in contact with ``body_id``."""
        n = self._data.ncon
        if n == 0:
            return set()
        body_of = self._model.geom_bodyid
        b1, b2 = body_of[self._data.contact.geom1[:n]], body_of[self._data.contact.geom2[:n]]
        return set(b2[b1 == body_id].tolist()) | set(b1[b2 == body_id].tolist())

    def _lowest_point(self, body_id: int) -> float:
        """Lowest z over a body's geoms (bounding boxes rotated into the world frame)."""
        m, d = self._model, self._data
        lowest = np.inf
        for g in range(m.body_geomadr[body_id], m.body_geomadr[body_id] + m.body_geomnum[body_id]):
            center, half = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
            rot = d.geom_xmat[g].reshape(3, 3)
            z = d.geom_xpos[g, 2] + rot[2] @ center - np.abs(rot[2]) @ half
            lowest = min(lowest, z)
        return float(lowest)

    def _ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        site = self.kinematics.site_id
        return self._data.site_xpos[site].copy(), self._data.site_xmat[site].reshape(3, 3).copy()

    def _measure(self) -> Measurements:
        self._sync()
        d = self._data
        src, tgt = d.xpos[self._source_id].copy(), d.xpos[self._target_id].copy()
        offset = d.xmat[self._target_id].reshape(3, 3).T @ (src - tgt)
        touching = self._contacts_of(self._source_id)
        displacement = {i: float(np.linalg.norm(d.qpos[a:a + 2] - xy0))
                        for (i, a), xy0 in zip(self._free_qpos.items(), self._episode["initial_xy"])}
        others = [v for i, v in displacement.items() if i != self._source_id]
        return Measurements(
            ee_pos=self._ee_pose()[0], source_pos=src, target_pos=tgt, source_offset_in_target=offset,
            source_gap=self._lowest_point(self._source_id) - (tgt[2] + self.task.target_top),
            is_grasped=all(f in touching for f in self._finger_bodies),
            source_touches_only_target_or_robot=touching <= (self._arm_bodies | {self._target_id}),
            source_displacement=displacement.get(self._source_id, 0.0),
            max_other_displacement=max(others, default=0.0),
        )

    # ------------------------------------------------------------------ gym API
    @_privileged
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        m, d = self._model, self._data
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        d.qpos[self.kinematics.qpos_adr] = self._ready_qpos
        d.ctrl[self._arm_actuators] = self._ready_qpos
        d.qpos[self._finger_qpos] = robot.FINGER_OPEN
        d.qpos[self._finger_qpos + 1] = -robot.FINGER_OPEN
        d.ctrl[self._gripper_actuator] = robot.FINGER_OPEN

        layout = self.task.sample_layout(self.np_random)
        layout.update(self._distractor_layout(layout))
        for name, (xy, yaw) in layout.items():
            body = m.body(name)
            quat = yaw_quat(yaw)
            if body.mocapid[0] >= 0:
                d.mocap_pos[body.mocapid[0]] = [xy[0], xy[1], TABLE_TOP_Z]
                d.mocap_quat[body.mocapid[0]] = quat
            else:
                adr = self._free_qpos[body.id]
                d.qpos[adr:adr + 3] = [xy[0], xy[1], TABLE_TOP_Z + 0.05]
                d.qpos[adr + 3:adr + 7] = quat
        self._place_camera()
        mujoco.mj_forward(m, d)
        for i, adr in self._free_qpos.items():  # drop free objects onto the table
            d.qpos[adr + 2] += TABLE_TOP_Z + 0.001 - self._lowest_point(i)
        for _ in range(SETTLE_STEPS):
            mujoco.mj_step(m, d)
        d.time = 0.0
        mujoco.mj_forward(m, d)

        pos, mat = self._ee_pose()
        self._episode = {
            "step": 0, "target_pos": _frozen(pos), "target_mat": _frozen(mat), "gripper": 1.0, "grasp_streak": 0,
            "ever_grasped": False,
            "initial_xy": _frozen([d.qpos[a:a + 2] for a in self._free_qpos.values()]),
            "camera": (_frozen(m.cam_pos[self._camera_id]), _frozen(m.cam_quat[self._camera_id])),
            # the robot's own record (robot_feedback): the last command, the state it was given in, the state now
            "last_action": None, "last_action_state": None, "state": _frozen(self.proprio_state(), np.float32),
        }
        obs = self._observation()
        return obs, self._info(self._measure())

    @_privileged
    def step(self, action):
        reward, terminated, info = self.advance(action)
        return self._observation(), reward, terminated, False, info

    @_privileged
    def advance(self, action) -> tuple[float, bool, dict]:
        """:meth:`step` without the observation, so without a render: ``(reward, terminated, info)``.

        For replays whose frames nobody looks at (oracle scoring); the state it leaves, the
        reward and the info are those of ``step``.
        """
        sent = action
        action = self._check_action(action)
        ep = self._episode
        if not ep:
            raise RuntimeError("Call reset() before step().")
        ep["last_action"], ep["last_action_state"] = _frozen(sent, np.float32), ep["state"]
        ep["target_pos"] = _frozen(np.clip(ep["target_pos"] + action[:3], WORKSPACE_LOW, WORKSPACE_HIGH))
        ep["target_mat"] = _frozen(robot.euler_to_mat(action[3:6]) @ ep["target_mat"])
        ep["gripper"] = float(action[6])
        arm_q = self.kinematics.solve(self._data.qpos[self.kinematics.qpos_adr], ep["target_pos"], ep["target_mat"])
        self._data.ctrl[self._arm_actuators] = arm_q
        self._data.ctrl[self._gripper_actuator] = robot.gripper_to_finger(action[6])
        for _ in range(self._substeps):
            mujoco.mj_step(self._model, self._data)
        # Derived quantities (positions, contacts) for the new state, exactly as after a restore.
        mujoco.mj_forward(self._model, self._data)
        self._stale = False
        ep["step"] += 1
        ep["state"] = _frozen(self.proprio_state(), np.float32)

        m = self._measure()
        ep["grasp_streak"] = ep["grasp_streak"] + 1 if m.is_grasped else 0
        ep["ever_grasped"] = ep["ever_grasped"] or m.is_grasped
        info = self._info(m)
        reward = float(sum(info["reward_terms"].values()))
        terminated = bool(self.terminate_on_success and info["is_success"])
        return reward, terminated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return self._render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------ simulator state
    @_privileged
    def get_sim_state(self) -> SimState:
        """Snapshot of the full simulation (MuJoCo state, task counters, RNG); microseconds."""
        physics = np.empty(self._state_size)
        mujoco.mj_getState(self._model, self._data, physics, _STATE_SPEC)
        # Episode entries are immutable (read-only arrays, ints, floats), so a shallow copy is a snapshot;
        # the bit generator's state getter already returns a fresh dict.
        return SimState(physics, dict(self._episode), self.np_random.bit_generator.state, self._signature)

    @_privileged
    def set_sim_state(self, state: SimState) -> None:
        """Restores a snapshot from :meth:`get_sim_state`; continuing is then bit-identical.

        Raises:
            TypeError: ``state`` is not a :class:`SimState`.
            ValueError: the snapshot comes from a different task, domain or model.
        """
        if not isinstance(state, SimState):
            raise TypeError(f"set_sim_state expects a SimState, got {type(state).__name__}.")
        if state.model_signature != self._signature:
            raise ValueError(f"SimState from {state.model_signature} cannot be restored into {self._signature}.")
        mujoco.mj_setState(self._model, self._data, state.physics, _STATE_SPEC)
        self._episode = dict(state.episode)
        self.np_random.bit_generator.state = state.rng
        if self._episode:
            self._model.cam_pos[self._camera_id], self._model.cam_quat[self._camera_id] = self._episode["camera"]
        # Positions and contacts are recomputed lazily: a planner that restores and steps at once
        # never pays for them, and mj_step recomputes them from the state anyway.
        self._stale = True

    def _sync(self) -> None:
        """Recomputes derived quantities (poses, contacts) after a restore."""
        if self._stale:
            mujoco.mj_forward(self._model, self._data)
            self._stale = False

    @_privileged
    def observation(self) -> dict:
        """The observation of the current state (e.g. after :meth:`set_sim_state`)."""
        return self._observation()

    @_privileged
    def object_poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Privileged (position, rotation matrix) of the source and target objects."""
        self._sync()
        d = self._data
        return {key: (d.xpos[i].copy(), d.xmat[i].reshape(3, 3).copy())
                for key, i in (("source", self._source_id), ("target", self._target_id))}

    @_privileged
    def measurements(self) -> tuple[Measurements, int]:
        """Privileged geometric facts of the current state and the number of consecutive steps the source has
        been grasped (what a state-feedback expert reads to know its phase)."""
        return self._measure(), int(self._episode.get("grasp_streak", 0))

    @_privileged
    def controller_target(self) -> tuple[np.ndarray, np.ndarray, float]:
        """The held end-effector target (position, rotation matrix) and gripper command, read from the simulator.

        What a real robot's controller reports of it is :meth:`robot_feedback` (readable while sealed).
        """
        ep = self._episode
        return ep["target_pos"].copy(), ep["target_mat"].copy(), ep["gripper"]

    def robot_feedback(self) -> RobotFeedback:
        """What the arm's controller reports, as a real robot's does: the last action it executed, the proprio
        state it was taken in and the position it holds the end effector at (readable while sealed).

        Raises:
            RuntimeError: before ``reset``.
        """
        ep = self._episode
        if not ep:
            raise RuntimeError("Call reset() before robot_feedback().")
        last, before = ep["last_action"], ep["last_action_state"]
        return RobotFeedback(last_action=None if last is None else last.copy(),
                             last_action_state=None if before is None else before.copy(),
                             target_position=np.asarray(ep["target_pos"], np.float32)[:3].copy())

    @staticmethod
    def idle_actions(actions: np.ndarray) -> np.ndarray:
        """'Stay put' versions of (..., 7) actions: no motion, the same gripper command."""
        held = np.zeros_like(actions)
        held[..., 6] = actions[..., 6]
        return held

    # ------------------------------------------------------------------ helpers
    def _check_action(self, action) -> np.ndarray:
        arr = np.asarray(action)
        if arr.dtype.kind not in "fiu":
            raise ValueError(f"Action must be a real numeric array, got dtype {arr.dtype} ({action!r}).")
        if arr.shape != (ACTION_DIM,):
            raise ValueError(f"Action must have shape ({ACTION_DIM},) [dx, dy, dz, droll, dpitch, dyaw, gripper], "
                             f"got shape {arr.shape}.")
        arr = arr.astype(np.float64)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"Action contains NaN or inf: {arr.tolist()}.")
        return np.clip(arr, ACTION_LOW, ACTION_HIGH)

    def _distractor_layout(self, taken: dict) -> dict:
        layout, used = {}, [xy for xy, _ in taken.values()]
        for i in range(self.domain.num_distractors):
            for _ in range(100):
                xy = self.np_random.uniform([0.15, -0.25], [0.45, 0.25])
                if all(np.linalg.norm(xy - u) > 0.11 for u in used):
                    break
            used.append(xy)
            layout[f"distractor{i}"] = (xy, float(self.np_random.uniform(-np.pi, np.pi)))
        return layout

    def _place_camera(self):
        pos, quat = (v.copy() for v in self._camera_home)
        if self.domain.camera_jitter > 0:
            pos = pos + self.np_random.uniform(-1, 1, 3) * self.domain.camera_jitter
            quat = robot.look_at_quat(pos, self.domain.camera_target)
        self._model.cam_pos[self._camera_id], self._model.cam_quat[self._camera_id] = pos, quat

    def _render(self) -> np.ndarray:
        if self._renderer is None:
            try:
                self._renderer = mujoco.Renderer(self._model, *self.image_size)
            except Exception as err:
                from .gl import HOW_TO_FIX
                raise RuntimeError(f"MuJoCo could not open a {self._model.vis.global_.offwidth}px GL context "
                                   f"with MUJOCO_GL={__import__('os').environ.get('MUJOCO_GL')!r} ({err}); "
                                   f"{HOW_TO_FIX}.") from err
        self._renderer.update_scene(self._data, camera=self._camera_id)
        return self._renderer.render().copy()

    def proprio_state(self) -> np.ndarray:
        """The observation's ``state`` now, without rendering: (7,) [x, y, z, roll, pitch, yaw, opening]."""
        self._sync()
        pos, mat = self._ee_pose()
        opening = (self._data.qpos[self._finger_qpos] - robot.FINGER_CLOSED) / (robot.FINGER_OPEN - robot.FINGER_CLOSED)
        # Orientation relative to the gripper-down ready pose, so it is free of gimbal lock there.
        return np.concatenate([pos, robot.mat_to_euler(mat @ DOWN.T), [opening]]).astype(np.float32)

    def _observation(self) -> dict:
        state = self.proprio_state()
        return {"image": self._render(), "instruction": self.task.instruction, "state": state}

    def _info(self, m: Measurements) -> dict:
        ep = self._episode
        consecutive = ep["grasp_streak"] >= CONSECUTIVE_GRASP_STEPS
        on_target = self.task.is_on_target(m)
        return {
            "is_success": on_target,
            "is_grasped": m.is_grasped,
            "consecutive_grasp": consecutive,
            "partial_success": ep["ever_grasped"],
            "moved_correct_obj": m.source_displacement > 0.03 and m.source_displacement > m.max_other_displacement,
            "gripper_object_distance": float(np.linalg.norm(m.ee_pos - m.source_pos)),
            "object_target_distance": self.task.object_target_distance(m),
            "ee_pos": m.ee_pos, "source_pos": m.source_pos, "target_pos": m.target_pos,
            "reward_terms": self.task.reward_terms(m, consecutive, on_target),
        }


def _frozen(arr, dtype=float) -> np.ndarray:
    """A read-only copy: episode entries are replaced, never mutated, so snapshots can share them."""
    arr = np.array(arr, dtype=dtype)
    arr.setflags(write=False)
    return arr


def _reason(reason) -> str:
    if not isinstance(reason, str) or not reason.strip():
        raise ValueError(f"A seal needs a reason (a non-empty str), got {reason!r}.")
    return reason
