"""Put the carrot on the plate (SimplerEnv ``widowx_carrot_on_plate``)."""

import mujoco
import numpy as np

from ..scene import free_body, static_body
from ..task import Task

CAPSULE, CYLINDER, ELLIPSOID = mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_ELLIPSOID


class PutCarrotOnPlate(Task):
    name = "put_carrot_on_plate"
    instruction = "put carrot on plate"
    source, target = "carrot", "plate"
    target_half_extent = (0.07, 0.07)
    target_top = 0.012
    require_isolated = True
    xy_target_distance = False
    grasp_height = 0.0
    place_height = 0.035

    def build(self, world):
        free_body(world, "carrot", mass=0.03, geoms=[
            dict(type=CAPSULE, size=[0.013, 0.035, 0], quat=[0.7071068, 0, 0.7071068, 0], rgba=[0.95, 0.45, 0.05, 1],
                 weight=0.9),
            dict(type=ELLIPSOID, size=[0.018, 0.008, 0.006], pos=[0.058, 0, 0], rgba=[0.2, 0.6, 0.15, 1],
                 contype=0, conaffinity=0, weight=0.1),
        ])
        static_body(world, "plate", geoms=[
            dict(type=CYLINDER, size=[0.075, 0.006, 0], pos=[0, 0, 0.006], rgba=[0.93, 0.93, 0.88, 1]),
            dict(type=CYLINDER, size=[0.05, 0.0065, 0], pos=[0, 0, 0.006], rgba=[0.85, 0.86, 0.8, 1],
                 contype=0, conaffinity=0),
        ])

    def sample_layout(self, rng):
        return {
            "carrot": (rng.uniform([0.24, -0.16], [0.34, -0.06]), float(rng.uniform(-np.pi / 3, np.pi / 3))),
            "plate": (rng.uniform([0.26, 0.07], [0.34, 0.14]), 0.0),
        }


TASK = PutCarrotOnPlate
