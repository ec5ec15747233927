"""Scoring without a simulator: the task reward's formula on what a robot perceives.

A robot has its camera frames, its proprio state, the instruction and the actions it sent.
The shipped SFT VLA's object head (:meth:`CompactVLA.locate`) turns a frame into source and
target positions (metres, robot base frame, after undoing the policy's state
normalisation), which :class:`PerceivedReward` puts into the task reward's formula
(``envs/task.py``): before a grasp ``-2 x`` gripper-source distance, after it the grasp
bonus ``-2 x`` source-target distance, ``+1`` for a grasp held to the end of the plan and
the on-target bonus when the source rests on the target.

:func:`perception_features` gathers the same quantities (and the perceived reward) as a
feature vector per candidate, the input of the learned ranker (:mod:`.reward_ranker`).

Where positions come from: the target rests on the table and is read from the real
frame the plan starts from (sharp, even when the final frame is imagined). The source is
read from the start frame while it is not grasped (it rests where it was), and from the
final frame for the on-target test; while it is grasped, it sits between the fingers, so
the proprio end-effector position stands in for it.
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache

import numpy as np
import torch

from sitcom_gym.catalog import GRIPPER, MAX_ROTATION, MAX_TRANSLATION, OPENING, STATE_DIM

from .base import Rollouts

# Gripper opening (proprio state, 1 = open) above which closed fingers hold something: closed
# on nothing they read 0.0-0.09, on the thin spoon 0.14-0.16, on the thick objects 0.3-1.0, so
# the opening alone cannot tell a grasp from an open gripper; the plan's gripper command can.
CLOSED_ON_NOTHING = 0.10
GRASP_RADIUS = 0.04  # end effector within this of the estimated source (m) to count as a grasp
HELD_STEPS = 5  # the env's consecutive-grasp length (envs.base.CONSECUTIVE_GRASP_STEPS)
MAX_ACTION = np.array([MAX_TRANSLATION] * 3 + [MAX_ROTATION] * 3 + [1.0])  # the env clips actions to these bounds


@dataclasses.dataclass(frozen=True)
class TaskSpec:
    """The reward constants of one task, looked up by its instruction."""

    name: str
    instruction: str
    grasp_bonus: float
    on_target_bonus: float
    half_extent: float  # the smaller half size of the target's support region (m)
    xy_target_distance: bool
    index: int  # position in :func:`task_specs` (a stable one-hot order)


@lru_cache(maxsize=1)
def task_specs() -> dict[str, TaskSpec]:
    """Instruction -> :class:`TaskSpec` for every task in ``envs/tasks/``."""
    from sitcom_gym.envs.task import load_task, task_names

    specs = {}
    for i, name in enumerate(task_names()):
        t = load_task(name)
        specs[t.instruction] = TaskSpec(name, t.instruction, float(t.grasp_bonus), float(t.on_target_bonus),
                                        float(min(t.target_half_extent)), bool(t.xy_target_distance), i)
    return specs


def task_spec(instruction: str) -> TaskSpec:
    """The task an instruction asks for.

    Raises:
        ValueError: an instruction no task uses (the perceived reward knows only these tasks).
    """
    specs = task_specs()
    if instruction not in specs:
        raise ValueError(f"No task has the instruction {instruction!r}; the perceived reward knows "
                         f"{sorted(specs)}.")
    return specs[instruction]


class ObjectLocator:
    """A compact VLA's object head alone: frames -> source and target xyz in metres.

    Args:
        model: a :class:`~sitcom_gym.policies.vla.CompactVLA` with an object head.
        state_mean, state_std: the policy's proprio-state statistics (the head's units).
        word_tokenizer: the policy's vocabulary (read only when the head reads the instruction).
    """

    def __init__(self, model, state_mean, state_std, word_tokenizer=None):
        if model.object_head is None:
            raise ValueError("The locator needs a VLA with an object head (VLAConfig.object_head).")
        self.model = model.eval()
        self.mean = np.tile(np.asarray(state_mean, np.float64)[:3], 2)
        self.std = np.tile(np.asarray(state_std, np.float64)[:3], 2)
        self.word_tokenizer = word_tokenizer
        self.image_size = int(model.config.image_size)

    @classmethod
    def from_policy(cls, policy="sft-imagination") -> "ObjectLocator":
        """From a :class:`~sitcom_gym.policies.vla.VLAPolicy` or its name / checkpoint path."""
        if isinstance(policy, str):
            from sitcom_gym.policies.adapters import load_policy

            policy = load_policy(policy)
        model = getattr(policy, "model", None)
        if model is None or not hasattr(model, "locate"):
            raise TypeError(f"The locator needs a compact-VLA policy, got {type(policy).__name__}.")
        return cls(model, policy.state_mean, policy.state_std, policy.word_tokenizer)

    def state_dict(self) -> dict:
        """The weights :meth:`locate` reads, the VLA config and the statistics (a few 100 kB)."""
        names = {id(p): n for n, p in self.model.named_parameters()}
        return {"config": dataclasses.asdict(self.model.config),
                "weights": {names[id(p)]: p.detach().clone() for p in self.model.locate_parameters()},
                "state_mean": self.mean[:3].tolist(), "state_std": self.std[:3].tolist(),
                "words": None if self.word_tokenizer is None else self.word_tokenizer.state_dict()}

    @classmethod
    def from_state_dict(cls, state: dict) -> "ObjectLocator":
        from sitcom_gym.policies.tokenizer import WordTokenizer
        from sitcom_gym.policies.vla import CompactVLA, config_from_dict

        model = CompactVLA(config_from_dict(state["config"]))
        missing = set(state["weights"]) - set(dict(model.named_parameters()))
        if missing:
            raise ValueError(f"Locator weights {sorted(missing)} do not fit the VLA config {state['config']}.")
        model.load_state_dict(state["weights"], strict=False)
        words = WordTokenizer.from_state_dict(state["words"]) if state.get("words") else None
        mean, std = np.zeros(7), np.ones(7)
        mean[:3], std[:3] = state["state_mean"], state["state_std"]
        return cls(model, mean, std, words)

    def to(self, device) -> "ObjectLocator":
        """Moves the VLA it reads to ``device`` (a ``torch.device``); :meth:`locate` still returns numpy."""
        self.model.to(device)
        return self

    def check_frames(self, images) -> np.ndarray:
        images = np.asarray(images)
        s = self.image_size
        if images.ndim != 4 or images.shape[1:] != (s, s, 3) or images.dtype != np.uint8:
            raise ValueError(f"The object locator reads (B, {s}, {s}, 3) uint8 frames, got "
                             f"{images.shape} {images.dtype}.")
        return images

    @torch.inference_mode()
    def locate(self, images, instructions=None) -> np.ndarray:
        """(B, H, W, 3) uint8 frames -> (B, 6) float64 [source xyz, target xyz] in metres."""
        images = self.check_frames(images)
        device = next(self.model.parameters()).device
        frames = torch.from_numpy(np.ascontiguousarray(images)).to(device).permute(0, 3, 1, 2).float().div_(255.0)
        pooled = None
        if self.model.config.object_text:
            if instructions is None or self.word_tokenizer is None:
                raise ValueError("This locator's object head reads the instruction: pass one per frame.")
            words = torch.from_numpy(self.word_tokenizer.encode(list(instructions))).to(device)
            pooled = self.model._instruction(words)[2]
        keypoints = self.model._keypoints(frames - 0.5)[1]
        objects = self.model._objects(keypoints, pooled)
        return objects.double().cpu().numpy() * self.std + self.mean


@dataclasses.dataclass
class Perception:
    """What one decision's candidates look like to the robot (n candidates)."""

    spec: TaskSpec
    source_0: np.ndarray  # (3,) source estimate on the real frame the plan starts from
    target_0: np.ndarray  # (3,) target estimate on that frame
    source: np.ndarray  # (n, 3) source estimate on each final frame
    target: np.ndarray  # (n, 3) target estimate on each final frame
    state_0: np.ndarray  # (7,) proprio state the plan starts from
    state: np.ndarray  # (n, 7) final proprio state
    gripper_commands: np.ndarray  # (n, l) gripper action of every plan step (-1 closed, +1 open)
    commanded_ee: np.ndarray  # (n, 3) start position plus the plan's summed translations (the arm's target)
    sharpness: np.ndarray  # (n,) final frame's high-frequency energy over the initial frame's
    states: np.ndarray | None = None  # (n, l + 1, 7) proprio state of every plan step, when the rollouts have it


def _check_rollouts(rollouts: Rollouts, who: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    final = rollouts.final_obs
    if final is None or "image" not in final or "state" not in final:
        raise ValueError(f"{who} needs the rollouts' final frames and proprio states (final_obs['image'], "
                         f"final_obs['state']).")
    initial = rollouts.initial_obs
    if not isinstance(initial, dict) or not all(k in initial for k in ("image", "state", "instruction")):
        raise ValueError(f"{who} needs the real observation the plan starts from (image, state, instruction).")
    n = rollouts.num_candidates
    states = np.asarray(final["state"], np.float64)
    images = np.asarray(final["image"])
    if states.shape != (n, STATE_DIM) or len(images) != n:
        raise ValueError(f"{who}: {n} candidates but final states {states.shape} and {len(images)} frames.")
    if not np.all(np.isfinite(states)):
        raise ValueError(f"{who}: final proprio states contain NaN or inf.")
    return images, states, np.asarray(initial["state"], np.float64), str(initial["instruction"])


def _sharpness(images: np.ndarray) -> np.ndarray:
    """Mean absolute horizontal + vertical pixel difference of each frame: (B,)."""
    x = images.astype(np.float32)
    return (np.abs(np.diff(x, axis=1)).mean((1, 2, 3)) + np.abs(np.diff(x, axis=2)).mean((1, 2, 3)))


def _state_trajectory(rollouts: Rollouts, final_states: np.ndarray, state_0: np.ndarray) -> np.ndarray | None:
    """The rollouts' (n, l + 1, 7) proprio states, or ``None`` when they were not recorded.

    Raises:
        ValueError: a trajectory of the wrong shape, not finite, or one that does not start at
            the start state and end at the final states (it belongs to other rollouts).
    """
    if rollouts.states is None:
        return None
    states = np.asarray(rollouts.states, np.float64)
    n, horizon = rollouts.actions.shape[:2]
    if states.shape != (n, horizon + 1, STATE_DIM) or not np.all(np.isfinite(states)):
        raise ValueError(f"Rollouts.states must be finite with shape {(n, horizon + 1, STATE_DIM)}, got "
                         f"{states.shape}.")
    if not (np.allclose(states[:, -1], final_states, atol=1e-5) and np.allclose(states[:, 0], state_0, atol=1e-5)):
        raise ValueError("Rollouts.states must start at the start state and end at the final states "
                         "(final_obs['state']); these belong to other rollouts.")
    return states


def perceive(rollouts: Rollouts, locator: ObjectLocator, who: str = "The perceived reward") -> Perception:
    """Reads a decision's candidates from frames, proprio states, instruction and actions only.

    The initial and the ``n`` final frames go through the object head in one batch.
    """
    images, states, state_0, instruction = _check_rollouts(rollouts, who)
    spec = task_spec(instruction)
    actions = np.clip(np.asarray(rollouts.actions, np.float64), -MAX_ACTION, MAX_ACTION)
    initial_image = np.asarray(rollouts.initial_obs["image"])[None]
    both = np.concatenate([locator.check_frames(initial_image), locator.check_frames(images)])
    located = locator.locate(both, [instruction] * len(both))
    sharp = _sharpness(both)
    return Perception(spec=spec, source_0=located[0, :3], target_0=located[0, 3:], source=located[1:, :3],
                      target=located[1:, 3:], state_0=state_0, state=states,
                      gripper_commands=actions[:, :, GRIPPER], commanded_ee=state_0[:3] + actions[:, :, :3].sum(1),
                      sharpness=sharp[1:] / max(float(sharp[0]), 1e-6),
                      states=_state_trajectory(rollouts, states, state_0))


@dataclasses.dataclass
class SourceTrack:
    """Where the source went along each of ``n`` plans (:func:`track_source`).

    Attributes:
        source: (n, 3) the source at the end of the plan.
        holding: (n,) the fingers hold it at the end.
        captured: (n,) they held it at some step of the plan.
    """

    source: np.ndarray
    holding: np.ndarray
    captured: np.ndarray


def closes_on_something(opening) -> np.ndarray:
    """Whether fingers told to close stopped on something: closed on nothing they read ~0."""
    return np.asarray(opening) > CLOSED_ON_NOTHING


def trailing_closed(gripper_commands) -> np.ndarray:
    """How many of each plan's last gripper commands are "close" in a row.

    Args:
        gripper_commands: (n, l) gripper actions, l >= 1 (negative: close).

    Returns:
        (n,) int counts in [0, l].
    """
    closed = np.asarray(gripper_commands) < 0
    return np.where(closed.all(1), closed.shape[1], np.argmax(~closed[:, ::-1], axis=1))


def track_source(p: Perception) -> SourceTrack:
    """Follows the source through each plan without reading the frames after the start one.

    The source rests at its start-frame estimate until a stretch of "close" commands begins
    with the end effector within ``GRASP_RADIUS`` of it (in the state before the stretch's
    first action or after it) and ends, or the plan ends, with the fingers stopped on
    something. During the stretch it moves with the end effector, at the offset it had from
    the end effector when the stretch began; when the gripper opens again it stays where it
    was let go, back at its start height. Imagined final frames blur a carried object; the
    predicted proprio states do not.

    Args:
        p: a decision's perception with its state trajectory (``p.states``).

    Returns:
        The :class:`SourceTrack` of its ``n`` plans.

    Raises:
        ValueError: the perception has no state trajectory (``Rollouts.states``).
    """
    if p.states is None:
        raise ValueError("Tracking the source needs the proprio state of every plan step (Rollouts.states).")
    ee, opening = p.states[:, :, :3], p.states[:, :, OPENING]  # index t: the state before action t
    closing = p.gripper_commands < 0
    n, horizon = closing.shape
    source = np.repeat(p.source_0[None], n, 0).astype(np.float64)
    holding, captured = np.zeros(n, bool), np.zeros(n, bool)
    for i in range(n):
        t = 0
        while t < horizon:
            if not closing[i, t]:
                t += 1
                continue
            end = t  # the stretch of "close" actions t..end; the fingers' state after it is end + 1
            while end + 1 < horizon and closing[i, end + 1]:
                end += 1
            near = np.linalg.norm(ee[i, t:t + 2] - source[i], axis=1).min() < GRASP_RADIUS
            if near and closes_on_something(opening[i, end + 1]):
                offset = source[i] - ee[i, t]
                captured[i] = True
                source[i] = ee[i, end + 1] + offset
                holding[i] = end + 1 == horizon
                if not holding[i]:  # let go after the stretch: it stays there, on the table
                    source[i, 2] = p.source_0[2]
            t = end + 1
    return SourceTrack(source=source, holding=holding, captured=captured)


@dataclasses.dataclass
class TaskState:
    """What the task reward reads of each of ``n`` candidates' final states.

    Attributes:
        ee: (n, 3) end effector.
        source: (n, 3) source object.
        target: (n, 3) target object.
        grasped: (n,) the fingers hold the source.
        held: (n,) and have held it for the task's consecutive-grasp length.
        on_target: (n,) the source rests on the target.
    """

    ee: np.ndarray
    source: np.ndarray
    target: np.ndarray
    grasped: np.ndarray
    held: np.ndarray
    on_target: np.ndarray


def formula_score(spec: TaskSpec, s: TaskState) -> np.ndarray:
    """(n,) float64 the task reward's formula on a state: the sum of :func:`task_terms`."""
    return _terms_total(task_terms(spec, s))


def _terms_total(terms: dict) -> np.ndarray:
    return np.sum(list(terms.values()), axis=0).astype(np.float64)


def task_terms(spec: TaskSpec, s: TaskState) -> dict[str, np.ndarray]:
    """The task reward's terms (``envs/task.py``) of a state.

    Args:
        spec: the task's reward constants.
        s: the candidates' final states.

    Returns:
        Term name -> (n,) values, as the env's ``info["reward_terms"]`` names them.
    """
    delta = s.source - s.target
    distance = np.linalg.norm(delta[:, :2] if spec.xy_target_distance else delta, axis=1)
    return {"reach": np.where(s.grasped, 0.0, -2.0 * np.linalg.norm(s.ee - s.source, axis=1)),
            "grasp": s.grasped * spec.grasp_bonus,
            "place": np.where(s.grasped, -2.0 * distance, 0.0),
            "consecutive_grasp": s.held * 1.0,
            "on_target": s.on_target * spec.on_target_bonus}


POOL_RADIUS = 0.02  # final-frame source estimates this close to the start frame's are looks at a resting source (m)


def pooled_resting_source(p: Perception, grasped: np.ndarray) -> np.ndarray:
    """Where the source rests, from every frame of the decision that sees it at rest.

    The start frame and the final frames of the candidates that do not hold it (by ``grasped``)
    look at the same resting source, each with the arm elsewhere: the mean of the start
    frame's estimate and of those final-frame estimates within ``POOL_RADIUS`` of it is a
    steadier estimate than one frame's.

    Args:
        p: a decision's perception.
        grasped: (n,) which candidates hold the source at the end.

    Returns:
        (n, 3): the pooled estimate, except for a candidate that holds nothing and whose own
        final estimate lies farther than ``POOL_RADIUS`` from the start one: it moved the
        source (a push), so its own estimate. Candidates that hold the source get the pooled
        estimate (where it rested).
    """
    at_rest = (np.linalg.norm(p.source - p.source_0, axis=1) < POOL_RADIUS) & ~grasped
    pooled = np.concatenate([p.source_0[None], p.source[at_rest]]).mean(0)
    return np.where(at_rest[:, None] | grasped[:, None], pooled, p.source)


def perceived_state(p: Perception, tracked: bool = False, pooled: bool = False,
                    grasped: np.ndarray | None = None) -> TaskState:
    """The :class:`TaskState` a robot perceives.

    "Grasped": the plan's last gripper command is "close", the fingers did not close on
    nothing (opening > ``CLOSED_ON_NOTHING``) and the end effector is within
    ``GRASP_RADIUS`` of the source as seen at the start or at the end, or (with a state
    trajectory) was within it of the start-frame source when the final stretch of "close"
    commands began: a carried source is often hidden by the fingers on the final frame. A grasped source
    sits between the fingers (the end effector stands in for it); one not grasped rests
    where the start frame has it. "Held": grasped, and the last ``HELD_STEPS`` commands
    closed. "On target": not grasped, not closing, and the source seen on the final frame
    lies over the target (xy) within the target's smaller half extent.

    Args:
        p: a decision's perception.
        tracked: :func:`track_source` decides the grasp and where the source is, from every
            plan step.
        pooled: a source at rest is read from every frame of the decision
            (:func:`pooled_resting_source`); a pushed one from its own final frame.
        grasped: (n,) a grasp flag to use instead of the perceived one (the error budget's
            "true grasp"); the source, "held" and "on target" then follow from it.

    Raises:
        ValueError: ``tracked`` and ``pooled`` together (the track already places a released
            source), or no state trajectory with ``tracked``.
    """
    if tracked and pooled:
        raise ValueError("perceived_state: choose tracked or pooled, not both.")
    ee, opening = p.state[:, :3], p.state[:, OPENING]
    n = len(ee)
    closing = p.gripper_commands[:, -1] < 0
    target = np.broadcast_to(p.target_0, (n, 3))
    if tracked:
        track = track_source(p)
        perceived_grasp, source_end, resting = track.holding, track.source, track.source
    else:
        near_source = np.minimum(np.linalg.norm(ee - p.source, axis=1), np.linalg.norm(ee - p.source_0, axis=1))
        if p.states is not None:
            stretch_start = p.gripper_commands.shape[1] - trailing_closed(p.gripper_commands)
            ee_closing = p.states[np.arange(n), stretch_start, :3]
            near_source = np.minimum(near_source, np.linalg.norm(ee_closing - p.source_0, axis=1))
        perceived_grasp = closing & closes_on_something(opening) & (near_source < GRASP_RADIUS)
        source_end, resting = p.source, np.broadcast_to(p.source_0, (n, 3))
    grasped = perceived_grasp if grasped is None else np.asarray(grasped, bool)
    if pooled:
        resting = pooled_resting_source(p, grasped)
    held = grasped & np.all(p.gripper_commands[:, -HELD_STEPS:] < 0, axis=1)
    on_target = ~grasped & ~closing & (np.linalg.norm((source_end - target)[:, :2], axis=1) < p.spec.half_extent)
    return TaskState(ee=ee, source=np.where(grasped[:, None], ee, resting), target=target, grasped=grasped,
                     held=held, on_target=on_target)


class PerceivedReward:
    """The task reward's formula on perceived positions: frames, proprio state, instruction, actions.

    Never reads the simulator (``real_env``, ``final_infos``); works on rendered and imagined
    final frames alike.

    Args:
        locator: an :class:`ObjectLocator`, or the name / checkpoint path of a VLA with an
            object head (default: the imagination-tolerant SFT VLA, the locator of the shipped learned reward).
        pooled: read a resting source from every frame of the decision, not the start frame
            alone (:func:`pooled_resting_source`).
    """

    def __init__(self, locator="sft-imagination", pooled: bool = False):
        self.locator = locator if isinstance(locator, ObjectLocator) else ObjectLocator.from_policy(locator)
        self.image_size = self.locator.image_size
        self.pooled = bool(pooled)

    def score(self, rollouts: Rollouts) -> np.ndarray:
        p = perceive(rollouts, self.locator)
        return formula_score(p.spec, perceived_state(p, pooled=self.pooled))


def perception_features(p: Perception) -> np.ndarray:
    """(n, F) float32 features of one decision's candidates (columns named by :func:`feature_names`):
    positions, distances, proprio state, gripper commands, sharpness and the perceived reward's terms."""
    state = perceived_state(p)
    n = len(p.state)
    ee, opening = p.state[:, :3], p.state[:, OPENING:OPENING + 1]
    tgt0 = np.broadcast_to(p.target_0, (n, 3))
    src0 = np.broadcast_to(p.source_0, (n, 3))
    onehot = np.zeros((n, len(task_specs())))
    onehot[:, p.spec.index] = 1.0

    def dist(a, b, xy=False):
        d = a - b
        return np.linalg.norm(d[:, :2] if xy else d, axis=1, keepdims=True)

    cmds = p.gripper_commands
    last_commands = np.concatenate([np.repeat(cmds[:, :1], max(0, 3 - cmds.shape[1]), 1), cmds], 1)[:, -3:]
    closed = cmds < 0
    trailing = trailing_closed(cmds)
    columns = [
        onehot, ee, opening, p.state[:, 3:6], ee - p.state_0[:3], np.broadcast_to(p.state_0[[2, 6]], (n, 2)),
        p.source, p.target, src0, tgt0,
        ee - src0, ee - p.source, p.source - src0, p.source - tgt0, ee - tgt0, p.target - tgt0,
        dist(ee, src0), dist(ee, p.source), dist(p.source, src0), dist(p.source, tgt0), dist(p.source, tgt0, True),
        dist(ee, tgt0), dist(ee, tgt0, True),
        p.commanded_ee, p.commanded_ee - src0, p.commanded_ee - tgt0, dist(p.commanded_ee, src0),
        dist(p.commanded_ee, tgt0), dist(p.commanded_ee, tgt0, True), dist(p.commanded_ee, ee),
        last_commands, closed.mean(1, keepdims=True), trailing[:, None] / cmds.shape[1],
        p.sharpness[:, None], *_term_columns(task_terms(p.spec, state)),
    ]
    return np.concatenate([np.asarray(c, np.float64).reshape(n, -1) for c in columns], 1).astype(np.float32)


PERCEIVED_TERMS = ("reach", "grasp", "place", "consecutive_grasp", "on_target")


def _term_columns(terms: dict) -> list:
    """The columns of a formula's terms: (n, 5) in ``PERCEIVED_TERMS`` order, then (n, 1) their sum."""
    return [np.stack([terms[k] for k in PERCEIVED_TERMS], 1), _terms_total(terms)[:, None]]


def feature_names() -> tuple[str, ...]:
    """Names of the columns of :func:`perception_features`."""
    return tuple(
        [f"task_{spec.name}" for spec in sorted(task_specs().values(), key=lambda s: s.index)]
        + ["ee_x", "ee_y", "ee_z", "opening", "roll", "pitch", "yaw"]
        + [f"ee_moved_{a}" for a in "xyz"] + ["ee_z_0", "opening_0"]
        + [f"{what}_{a}" for what in ("source", "target", "source_0", "target_0", "ee_to_source_0", "ee_to_source",
                                      "source_moved", "source_to_target_0", "ee_to_target_0", "target_moved")
           for a in "xyz"]
        + ["d_ee_source_0", "d_ee_source", "d_source_moved", "d_source_target_0", "d_source_target_0_xy",
           "d_ee_target_0", "d_ee_target_0_xy"]
        + [f"{what}_{a}" for what in ("commanded_ee", "commanded_ee_to_source_0", "commanded_ee_to_target_0")
           for a in "xyz"]
        + ["d_commanded_ee_source_0", "d_commanded_ee_target_0", "d_commanded_ee_target_0_xy", "d_commanded_ee_ee",
           "gripper_command_-3", "gripper_command_-2",
           "gripper_command_-1", "closed_fraction", "trailing_closed",
           "sharpness"]
        + [f"perceived_{k}" for k in PERCEIVED_TERMS] + ["perceived_reward"])
