"""Put the eggplant into the yellow basket (SimplerEnv ``widowx_put_eggplant_in_basket``)."""

import mujoco
import numpy as np

from ..scene import free_body, static_body
from ..task import Task

BOX, CYLINDER, ELLIPSOID = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_ELLIPSOID
INNER = (0.075, 0.065)  # basket inner half size
WALL, RIM = 0.006, 0.05
YELLOW = [0.95, 0.8, 0.15, 1]


class PutEggplantInBasket(Task):
    name = "put_eggplant_in_basket"
    instruction = "put eggplant into yellow basket"
    source, target = "eggplant", "basket"
    target_half_extent = INNER
    target_top = 0.006
    max_gap = 0.06
    on_target_bonus = 8.0
    grasp_height = 0.0
    place_height = 0.065

    def build(self, world):
        free_body(world, "eggplant", mass=0.04, geoms=[
            dict(type=ELLIPSOID, size=[0.045, 0.021, 0.021], rgba=[0.35, 0.1, 0.4, 1], weight=0.95),
            dict(type=CYLINDER, size=[0.008, 0.01, 0], pos=[0.05, 0, 0], quat=[0.7071068, 0, 0.7071068, 0],
                 rgba=[0.25, 0.55, 0.2, 1], contype=0, conaffinity=0, weight=0.05),
        ])
        hx, hy = INNER
        walls = [dict(type=BOX, size=[hx + WALL, hy + WALL, 0.003], pos=[0, 0, 0.003], rgba=YELLOW)]
        for sx in (-1, 1):
            walls.append(dict(type=BOX, size=[WALL / 2, hy + WALL, RIM / 2], pos=[sx * (hx + WALL / 2), 0, RIM / 2],
                              rgba=YELLOW))
        for sy in (-1, 1):
            walls.append(dict(type=BOX, size=[hx + WALL, WALL / 2, RIM / 2], pos=[0, sy * (hy + WALL / 2), RIM / 2],
                              rgba=YELLOW))
        static_body(world, "basket", geoms=walls)

    def sample_layout(self, rng):
        return {
            "eggplant": (rng.uniform([0.22, -0.17], [0.32, -0.08]), float(rng.uniform(-np.pi / 3, np.pi / 3))),
            "basket": (rng.uniform([0.27, 0.08], [0.33, 0.13]), 0.0),
        }

    def reward_terms(self, m, consecutive_grasp, on_target):
        terms = super().reward_terms(m, consecutive_grasp, on_target)
        if m.is_grasped:  # also penalise carrying the eggplant high above the rim
            terms["place"] -= 2.0 * max(0.0, m.source_pos[2] - (m.target_pos[2] + RIM + 0.05))
        return terms


TASK = PutEggplantInBasket
