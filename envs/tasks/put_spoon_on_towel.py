"""Put the spoon on the towel (SimplerEnv ``widowx_spoon_on_towel``)."""

import mujoco
import numpy as np

from ..scene import free_body, static_body
from ..task import Task

BOX, ELLIPSOID = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_ELLIPSOID


class PutSpoonOnTowel(Task):
    name = "put_spoon_on_towel"
    instruction = "put the spoon on the towel"
    source, target = "spoon", "towel"
    target_half_extent = (0.07, 0.07)
    target_top = 0.004
    grasp_height = 0.0
    place_height = 0.03

    def build(self, world):
        # A chunky toy spoon: the handle is thick enough for the closed fingers (12 mm gap).
        free_body(world, "spoon", mass=0.03, geoms=[
            dict(type=BOX, size=[0.045, 0.009, 0.009], rgba=[0.75, 0.75, 0.8, 1], weight=0.6),
            dict(type=ELLIPSOID, size=[0.024, 0.017, 0.009], pos=[0.065, 0, 0], rgba=[0.8, 0.8, 0.85, 1],
                 weight=0.4),
        ])
        static_body(world, "towel", geoms=[
            dict(type=BOX, size=[0.07, 0.07, 0.002], pos=[0, 0, 0.002], rgba=[0.25, 0.45, 0.75, 1]),
        ])

    def sample_layout(self, rng):
        return {
            "spoon": (rng.uniform([0.24, -0.16], [0.34, -0.06]), float(rng.uniform(-np.pi / 3, np.pi / 3))),
            "towel": (rng.uniform([0.26, 0.07], [0.34, 0.14]), float(rng.uniform(-0.3, 0.3))),
        }


TASK = PutSpoonOnTowel
