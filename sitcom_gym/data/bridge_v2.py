"""Reader for BridgeData V2 as published, mapped into :class:`~sitcom_gym.data.episodes.Episode` records.

Two published layouts are read:

* **raw trajectory folders** (``.../<date>/raw/traj_group<k>/traj<i>/``) holding
  ``images0/im_<t>.jpg`` (T + 1 frames of the main camera), ``obs_dict.pkl`` (its
  ``full_state`` is (T + 1, 7): xyz, roll-pitch-yaw, gripper), ``policy_out.pkl`` (T
  actions, each a 7-vector or a dict with ``"actions"``) and, when annotated,
  ``lang.txt`` (instruction lines, then ``confidence: ...``);
* **the numpy export** of ``bridgedata_raw_to_numpy.py`` (``.../train/out.npy``): an object
  array of trajectory dicts with ``observations`` / ``next_observations`` (lists of dicts
  with ``images0`` and ``state``), ``actions`` and, in later versions, ``language``.

Mapping into this project's conventions: images are squashed to ``image_size`` (as the
export squashes to 128x128); actions and states keep BridgeV2's end-effector delta /
pose layout, which is the layout of the WidowX envs, except the gripper: BridgeV2's
action gripper is in [0, 1] (1 = open) and becomes [-1, 1] here. BridgeV2 has no
success labels; like its exporter (which labels the last two steps with reward 1), a
demonstration is taken as successful at its end: ``flags["is_success"]`` is set at the
final step and ``meta["success_assumed"]`` says so.

Usage::

    python -m sitcom_gym.data.bridge_v2 /path/to/bridge_raw_or_numpy outputs/data/bridge_v2 --image-size 64
"""

from __future__ import annotations

import argparse
import os
import pickle
from pathlib import Path
from typing import Iterator

import numpy as np

from sitcom_gym.catalog import ACTION_DIM, STATE_DIM

from .episodes import Episode, episode_path, write_episode



def _resize(image: np.ndarray, size: int) -> np.ndarray:
    import cv2

    image = np.asarray(image, dtype=np.uint8)
    if image.ndim != 3 or image.shape[-1] != 3:
        raise ValueError(f"BridgeV2 images must be (H, W, 3), got {image.shape}.")
    if image.shape[:2] == (size, size):
        return image
    return cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA)


def _read_instruction(path: Path) -> str:
    """First instruction line of a ``lang.txt`` (lines before ``confidence: ...``)."""
    if not path.is_file():
        return ""
    for line in path.read_text().splitlines():
        line = line.strip()
        if line and not line.lower().startswith("confidence"):
            return line
    return ""


def _episode(images, states, actions, instruction: str, meta: dict, map_gripper: bool) -> Episode:
    images = np.asarray(images, dtype=np.uint8)
    states = np.asarray(states, dtype=np.float32)
    actions = np.asarray(actions, dtype=np.float32).reshape(len(actions), -1)
    t = len(actions)
    if states.shape != (t + 1, STATE_DIM):
        raise ValueError(f"BridgeV2 trajectory {meta.get('source')} has states of shape {states.shape}, "
                         f"expected {(t + 1, STATE_DIM)} for {t} actions.")
    if actions.shape[1] != ACTION_DIM:
        raise ValueError(f"BridgeV2 trajectory {meta.get('source')} has {actions.shape[1]}-D actions, expected 7.")
    if len(images) != t + 1:
        raise ValueError(f"BridgeV2 trajectory {meta.get('source')} has {len(images)} images for {t} actions.")
    if not (np.all(np.isfinite(states)) and np.all(np.isfinite(actions))):
        raise ValueError(f"BridgeV2 trajectory {meta.get('source')} holds non-finite states or actions.")
    if map_gripper:
        actions = actions.copy()
        actions[:, 6] = np.clip(actions[:, 6], 0.0, 1.0) * 2.0 - 1.0
    labeled = np.zeros(t, dtype=np.float32)
    labeled[-2:] = 1.0  # the BridgeV2 exporter's reward label: a demo succeeds at its end
    success = np.zeros(t, dtype=bool)
    if t:
        success[-1] = True
    return Episode(images=images, states=states, actions=actions, rewards=labeled.copy(),
                   reward_terms={"labeled_reward": labeled}, flags={"is_success": success},
                   instruction=instruction, meta={**meta, "domain": "bridge_v2", "success_assumed": True})


# ---------------------------------------------------------------------- raw folders
def find_raw_trajectories(root: str | os.PathLike) -> list[Path]:
    """Trajectory folders (those holding ``obs_dict.pkl`` and ``policy_out.pkl``) under ``root``, sorted."""
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"No BridgeV2 folder at {root}.")
    return sorted(p.parent for p in root.rglob("obs_dict.pkl") if (p.parent / "policy_out.pkl").is_file())


def read_raw_trajectory(traj_dir: str | os.PathLike, image_size: int = 64, camera: str = "images0",
                        map_gripper: bool = True) -> Episode:
    """One raw BridgeV2 trajectory folder as an Episode.

    Raises:
        FileNotFoundError: the folder misses a pickle or the camera's images.
        ValueError: inconsistent lengths or shapes.
    """
    from PIL import Image

    traj_dir = Path(traj_dir)
    for name in ("obs_dict.pkl", "policy_out.pkl"):
        if not (traj_dir / name).is_file():
            raise FileNotFoundError(f"BridgeV2 trajectory {traj_dir} has no {name}.")
    with open(traj_dir / "obs_dict.pkl", "rb") as fh:
        obs = pickle.load(fh)
    with open(traj_dir / "policy_out.pkl", "rb") as fh:
        policy_out = pickle.load(fh)
    actions = [step["actions"] if isinstance(step, dict) else step for step in policy_out]
    frames = sorted((traj_dir / camera).glob("im_*.jpg"), key=lambda p: int(p.stem.split("_")[1]))
    if not frames:
        raise FileNotFoundError(f"BridgeV2 trajectory {traj_dir} has no {camera}/im_*.jpg images.")
    images = []
    for frame in frames:
        with Image.open(frame) as im:
            images.append(_resize(np.asarray(im.convert("RGB")), image_size))
    return _episode(images, obs["full_state"], actions, _read_instruction(traj_dir / "lang.txt"),
                    {"source": str(traj_dir), "format": "bridge_v2_raw"}, map_gripper)


# ---------------------------------------------------------------------- numpy export
def read_numpy_export(path: str | os.PathLike, image_size: int = 64, camera: str = "images0",
                      map_gripper: bool = True) -> list[Episode]:
    """Every trajectory of one ``out.npy`` written by BridgeV2's ``bridgedata_raw_to_numpy.py``.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not an array of BridgeV2 trajectory dicts.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No BridgeV2 numpy export at {path}.")
    trajectories = np.load(path, allow_pickle=True)
    episodes = []
    for i, traj in enumerate(trajectories):
        if not isinstance(traj, dict) or not {"observations", "next_observations", "actions"} <= set(traj):
            raise ValueError(f"{path} entry {i} is not a BridgeV2 trajectory dict.")
        obs, last = traj["observations"], traj["next_observations"][-1]
        images = [_resize(o[camera], image_size) for o in obs] + [_resize(last[camera], image_size)]
        states = [o["state"] for o in obs] + [last["state"]]
        language = traj.get("language", "")
        if isinstance(language, (list, tuple, np.ndarray)):
            language = next((str(x) for x in language if x), "")
        episodes.append(_episode(images, states, traj["actions"], str(language or ""),
                                 {"source": f"{path}#{i}", "format": "bridge_v2_numpy"}, map_gripper))
    return episodes


def iter_bridge_v2(source: str | os.PathLike, image_size: int = 64, map_gripper: bool = True) -> Iterator[Episode]:
    """Episodes from a raw folder tree, an ``out.npy``, or a folder of numpy exports."""
    source = Path(source)
    if source.is_file():
        yield from read_numpy_export(source, image_size, map_gripper=map_gripper)
        return
    exports = sorted(source.rglob("out.npy")) if source.is_dir() else []
    if exports:
        for export in exports:
            yield from read_numpy_export(export, image_size, map_gripper=map_gripper)
        return
    trajectories = find_raw_trajectories(source)
    if not trajectories:
        raise ValueError(f"No BridgeV2 trajectories (raw folders or out.npy) under {source}.")
    for traj in trajectories:
        yield read_raw_trajectory(traj, image_size, map_gripper=map_gripper)


def convert(source: str | os.PathLike, out_folder: str | os.PathLike, image_size: int = 64,
            require_instruction: bool = True) -> int:
    """Writes BridgeV2 trajectories as episode files (atomically); returns how many were written.

    Trajectories without an instruction are skipped when ``require_instruction`` (a VLA needs one).
    """
    written = 0
    for episode in iter_bridge_v2(source, image_size):
        if require_instruction and not episode.instruction:
            continue
        write_episode(episode_path(out_folder, written), episode)
        written += 1
    return written


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description="Convert BridgeData V2 (raw folders or numpy export) to episodes.")
    parser.add_argument("source", help="raw BridgeV2 folder tree, an out.npy, or a folder of numpy exports")
    parser.add_argument("out", help="episode folder to write")
    parser.add_argument("--image-size", type=int, default=64)
    parser.add_argument("--keep-unlabeled", action="store_true", help="keep trajectories with no instruction")
    args = parser.parse_args(argv)
    count = convert(args.source, args.out, args.image_size, require_instruction=not args.keep_unlabeled)
    print(f"wrote {count} episodes to {args.out}")


if __name__ == "__main__":
    main()
