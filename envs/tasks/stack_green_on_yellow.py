"""Stack the green block on the yellow block (SimplerEnv ``widowx_stack_cube``)."""

import mujoco
import numpy as np

from ..scene import free_body
from ..task import Task

BOX = mujoco.mjtGeom.mjGEOM_BOX
HALF = 0.015  # 3 cm blocks


class StackGreenOnYellow(Task):
    name = "stack_green_on_yellow"
    instruction = "stack the green block on the yellow block"
    source, target = "green_block", "yellow_block"
    target_half_extent = (HALF, HALF)
    target_top = HALF
    require_isolated = True
    grasp_bonus = 3.0
    grasp_height = 0.0
    place_height = HALF * 2 + 0.006

    def build(self, world):
        free_body(world, "green_block", mass=0.03, geoms=[dict(type=BOX, size=[HALF] * 3, rgba=[0.2, 0.7, 0.25, 1])])
        free_body(world, "yellow_block", mass=0.1, geoms=[dict(type=BOX, size=[HALF] * 3, rgba=[0.95, 0.85, 0.1, 1])])

    def sample_layout(self, rng):
        green = rng.uniform([0.24, -0.14], [0.34, -0.05])
        yellow = rng.uniform([0.24, 0.05], [0.34, 0.14])
        return {"green_block": (green, float(rng.uniform(-0.6, 0.6))),
                "yellow_block": (yellow, float(rng.uniform(-0.6, 0.6)))}


TASK = StackGreenOnYellow
