"""What a tabletop task is: its objects, reset ranges, reward terms and success test.

A task holds logic only. Geometric queries (positions, contacts, grasps) live in
:class:`sitcom_gym.envs.base.WidowXEnv`, which hands the task a :class:`Measurements`.
Each task is one file in ``tasks/`` defining a ``Task`` subclass named ``TASK``.
"""

from __future__ import annotations

import dataclasses
import importlib
import pkgutil

import mujoco
import numpy as np


@dataclasses.dataclass(frozen=True)
class Measurements:
    """Privileged geometric facts about the scene after a control step."""

    ee_pos: np.ndarray
    source_pos: np.ndarray
    target_pos: np.ndarray
    source_offset_in_target: np.ndarray  # source position in the target's frame (m)
    source_gap: float  # source bottom minus target top (m)
    is_grasped: bool
    source_touches_only_target_or_robot: bool
    source_displacement: float  # horizontal distance moved since reset (m)
    max_other_displacement: float


class Task:
    """Base of the four tasks. Subclasses set the class attributes and build/reset methods.

    Attributes:
        instruction: the language instruction given to the policy.
        source, target: body names of the object to move and of where it goes.
        target_half_extent: (x, y) half size of the target's support region, in its frame.
        target_top: height of the target's support surface above its body origin.
        max_gap: largest allowed vertical gap between source bottom and target top.
        require_isolated: success also needs the source to touch nothing but target or robot.
        xy_target_distance: reward measures object-target distance in the plane only.
        grasp_bonus, on_target_bonus: reward terms after grasp / when on target.
        grasp_height: end-effector height above the source centre for the expert's grasp.
        place_height: end-effector height above the target top for the expert's release.
    """

    name: str = ""
    instruction: str = ""
    source: str = ""
    target: str = ""
    target_half_extent: tuple = (0.05, 0.05)
    target_top: float = 0.0
    max_gap: float = 0.02
    require_isolated: bool = False
    xy_target_distance: bool = True
    grasp_bonus: float = 2.0
    on_target_bonus: float = 10.0
    grasp_height: float = 0.0
    place_height: float = 0.04

    @property
    def max_episode_steps(self) -> int:
        """SimplerEnv's episode length, from the catalog (the registered ids use the same)."""
        from sitcom_gym.catalog import EPISODE_STEPS

        return EPISODE_STEPS[self.name]

    def build(self, world: mujoco.MjsBody) -> None:
        """Adds the task's objects to the scene's world body."""
        raise NotImplementedError

    def sample_layout(self, rng: np.random.Generator) -> dict[str, tuple[np.ndarray, float]]:
        """Object name -> (xy position, yaw) for a new episode."""
        raise NotImplementedError

    def is_on_target(self, m: Measurements) -> bool:
        """SimplerEnv's src_on_target: inside the target's extent + 3 mm, close above it."""
        inside = np.all(np.abs(m.source_offset_in_target[:2]) <= np.asarray(self.target_half_extent) + 0.003)
        close = -0.01 <= m.source_gap <= self.max_gap
        isolated = m.source_touches_only_target_or_robot or not self.require_isolated
        return bool(inside and close and isolated)

    def object_target_distance(self, m: Measurements) -> float:
        delta = m.source_pos - m.target_pos
        return float(np.linalg.norm(delta[:2] if self.xy_target_distance else delta))

    def reward_terms(self, m: Measurements, consecutive_grasp: bool, on_target: bool) -> dict[str, float]:
        """Dense reward terms in the style of the SITCOM authors' task rewards."""
        terms = {"reach": 0.0, "grasp": 0.0, "place": 0.0, "consecutive_grasp": 0.0, "on_target": 0.0}
        if m.is_grasped:
            terms["grasp"] = self.grasp_bonus
            terms["place"] = -2.0 * self.object_target_distance(m)
        else:
            terms["reach"] = -2.0 * float(np.linalg.norm(m.ee_pos - m.source_pos))
        if consecutive_grasp:
            terms["consecutive_grasp"] = 1.0
        if on_target:
            terms["on_target"] = self.on_target_bonus
        return terms


def task_names() -> list[str]:
    """Names of the task modules in ``tasks/`` (one file per task)."""
    from . import tasks

    return sorted(m.name for m in pkgutil.iter_modules(tasks.__path__) if not m.name.startswith("_"))


def load_task(name: str) -> Task:
    """Instantiates the task defined in ``tasks/<name>.py``.

    Raises:
        ValueError: no such task.
    """
    if not isinstance(name, str) or name not in task_names():
        raise ValueError(f"Unknown task {name!r}; choose one of {task_names()}.")
    return importlib.import_module(f"{__package__}.tasks.{name}").TASK()


def yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
