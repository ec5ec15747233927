"""Tabletop scene composition with ``mujoco.MjSpec``: table, lights, camera, visual domains.

Two visual domains share the same physics:

* ``"sim"`` — the evaluation look: light-grey table, neutral lighting, fixed camera.
* ``"bridge"`` — a clearly different look standing in for real BridgeV2 footage:
  wood-coloured checker table, warm light, a jittered camera pose per episode and
  distractor objects. Models pretrained on it and fine-tuned on ``"sim"`` reproduce
  the paper's Real2Sim gap.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from sitcom_gym import catalog

from .robot import load_arm_spec, look_at_quat

CAMERA = "bridge_cam"
TABLE_TOP_Z = 0.0
TABLE_HALF = (0.45, 0.5, 0.02)
TABLE_CENTER_X = 0.3
# Workspace where objects are placed and the end effector is allowed to go.
WORKSPACE_LOW = np.array(catalog.WORKSPACE_LOW)
WORKSPACE_HIGH = np.array(catalog.WORKSPACE_HIGH)


@dataclasses.dataclass(frozen=True)
class Domain:
    """Visual parameters of one domain."""

    name: str
    table_rgb1: tuple
    table_rgb2: tuple
    light_diffuse: tuple
    ambient: tuple
    camera_pos: tuple
    camera_target: tuple
    camera_jitter: float  # metres of per-episode camera position noise
    num_distractors: int
    fovy: float = 50.0


DOMAINS = {
    "sim": Domain("sim", (0.62, 0.62, 0.64), (0.58, 0.58, 0.60), (0.7, 0.7, 0.7), (0.35, 0.35, 0.35),
                  camera_pos=(0.62, 0.0, 0.40), camera_target=(0.27, 0.0, 0.0), camera_jitter=0.0,
                  num_distractors=0),
    "bridge": Domain("bridge", (0.55, 0.38, 0.22), (0.45, 0.30, 0.16), (0.85, 0.72, 0.55), (0.30, 0.26, 0.22),
                     camera_pos=(0.6, -0.1, 0.44), camera_target=(0.27, 0.0, 0.0), camera_jitter=0.025,
                     num_distractors=3, fovy=55.0),
}

DISTRACTOR_SHAPES = (
    (mujoco.mjtGeom.mjGEOM_CYLINDER, (0.018, 0.03, 0), (0.2, 0.4, 0.9, 1)),
    (mujoco.mjtGeom.mjGEOM_BOX, (0.02, 0.015, 0.015), (0.9, 0.2, 0.6, 1)),
    (mujoco.mjtGeom.mjGEOM_SPHERE, (0.02, 0, 0), (0.3, 0.8, 0.8, 1)),
)


def get_domain(name: str) -> Domain:
    """Looks up a visual domain by name, with an error listing the valid ones."""
    if name not in DOMAINS:
        raise ValueError(f"Unknown domain {name!r}; choose one of {sorted(DOMAINS)}.")
    return DOMAINS[name]


def new_scene(domain: Domain, image_size: tuple[int, int], shadows: bool = False,
              antialias: bool = False) -> mujoco.MjSpec:
    """Arm on a table with lights and the Bridge-like camera; tasks add their objects after.

    Shadows and multisample anti-aliasing are off by default: on a CPU (Mesa llvmpipe)
    shadows cost ~10x (the field notes: ~9 renders/s with the default shadow map), MSAA ~2x.
    """
    spec = load_arm_spec()
    spec.modelname = f"widowx_tabletop_{domain.name}"
    spec.option.timestep = 0.002  # 500 Hz physics
    spec.visual.quality.shadowsize = 4096 if shadows else 0
    spec.visual.quality.offsamples = 4 if antialias else 0
    spec.visual.global_.offheight = max(image_size[0], 64)
    spec.visual.global_.offwidth = max(image_size[1], 64)
    spec.visual.headlight.ambient = list(domain.ambient)
    spec.visual.headlight.diffuse = [0.3, 0.3, 0.3]

    tex = spec.add_texture(name="table_tex", type=mujoco.mjtTexture.mjTEXTURE_2D,
                           builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=128, height=128,
                           rgb1=list(domain.table_rgb1), rgb2=list(domain.table_rgb2))
    mat = spec.add_material(name="table_mat", texrepeat=[12, 12], texuniform=True)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name

    world = spec.worldbody
    world.add_light(name="key", pos=[0.3, 0.0, 1.5], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                    diffuse=list(domain.light_diffuse), castshadow=shadows)
    world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(TABLE_HALF),
                   pos=[TABLE_CENTER_X, 0.0, TABLE_TOP_Z - TABLE_HALF[2]], material="table_mat",
                   friction=[1.0, 0.005, 0.0001])
    world.add_camera(name=CAMERA, pos=list(domain.camera_pos), fovy=domain.fovy,
                     quat=list(look_at_quat(domain.camera_pos, domain.camera_target)))
    for i in range(domain.num_distractors):
        shape, size, rgba = DISTRACTOR_SHAPES[i % len(DISTRACTOR_SHAPES)]
        body = world.add_body(name=f"distractor{i}", pos=[0.0, 0.4 + 0.1 * i, 0.05])
        body.add_freejoint(name=f"distractor{i}_joint")
        body.add_geom(type=shape, size=list(size), rgba=list(rgba), mass=0.03)
    return spec


def free_body(world: mujoco.MjsBody, name: str, mass: float, geoms: list[dict]) -> mujoco.MjsBody:
    """Adds a free-floating object made of primitive geoms (dicts of MjsGeom fields)."""
    body = world.add_body(name=name, pos=[0.0, 0.0, 0.1])
    body.add_freejoint(name=f"{name}_joint")
    weights = [g.pop("weight", 1.0) for g in geoms]
    for i, (geom, weight) in enumerate(zip(geoms, weights)):
        body.add_geom(name=f"{name}_geom{i}", mass=mass * weight / sum(weights), condim=6,
                      friction=[1.2, 0.01, 0.002], **geom)
    return body


def static_body(world: mujoco.MjsBody, name: str, geoms: list[dict]) -> mujoco.MjsBody:
    """Adds an object fixed to the table (moved by editing its model pose at reset)."""
    body = world.add_body(name=name, pos=[0.3, 0.0, 0.0], mocap=True)
    for i, geom in enumerate(geoms):
        body.add_geom(name=f"{name}_geom{i}", **geom)
    return body
