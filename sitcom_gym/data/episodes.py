"""Episode storage in the HDF5 robomimic layout, one file per episode, written atomically.

Each episode file holds ``data/demo_0`` with ``obs/{image,state}``, ``next_obs/{image,state}``,
``actions``, ``rewards``, ``dones``, per-step ``reward_terms/*`` and ``flags/*`` (success
flags), and attributes (task, domain, seed, instruction, policy, success). A dataset is a
folder of such files. A file is written under a temporary name and renamed when complete,
so an interrupted collection leaves only whole episodes; readers ignore temporary files.
:func:`merge_episodes` writes the single-file robomimic form (``data/demo_<i>``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import zlib
from pathlib import Path

import h5py
import numpy as np

from sitcom_gym.atomic import atomic_path

SUFFIX = ".hdf5"
FLAGS = ("is_success", "is_grasped", "consecutive_grasp", "partial_success", "moved_correct_obj")


@dataclasses.dataclass
class Episode:
    """One recorded episode. Arrays are per step: ``T`` actions, ``T + 1`` observations."""

    images: np.ndarray  # (T + 1, H, W, 3) uint8
    states: np.ndarray  # (T + 1, 7) float32
    actions: np.ndarray  # (T, 7) float32
    rewards: np.ndarray  # (T,) float32
    reward_terms: dict[str, np.ndarray]
    flags: dict[str, np.ndarray]
    instruction: str
    meta: dict  # task, domain, seed, policy, ... (JSON-serialisable)
    # (T, 7) float32: what a labeller (the state-feedback expert) would have done in each visited state, for
    # DAgger; ``actions`` stay the executed ones, so replays and world models read true transitions
    expert_actions: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.actions)

    @property
    def success(self) -> bool:
        """SimplerEnv's episode success: the source is on target at the final step."""
        return bool(self.flags["is_success"][-1]) if len(self) else False

    def validate(self) -> None:
        t = len(self.actions)
        checks = {"images": (self.images, t + 1), "states": (self.states, t + 1), "rewards": (self.rewards, t)}
        if self.expert_actions is not None:
            checks["expert_actions"] = (self.expert_actions, t)
        checks.update({f"reward_terms/{k}": (v, t) for k, v in self.reward_terms.items()})
        checks.update({f"flags/{k}": (v, t) for k, v in self.flags.items()})
        for name, (arr, n) in checks.items():
            if len(arr) != n:
                raise ValueError(f"Episode field {name} has {len(arr)} entries, expected {n} for {t} actions.")
        if self.images.dtype != np.uint8 or self.images.ndim != 4 or self.images.shape[-1] != 3:
            raise ValueError(f"Episode images must be (T+1, H, W, 3) uint8, got {self.images.shape} {self.images.dtype}.")


def episode_path(folder: str | os.PathLike, index: int) -> Path:
    return Path(folder) / f"episode_{index:06d}{SUFFIX}"


def write_episode(path: str | os.PathLike, episode: Episode) -> Path:
    """Writes ``episode`` to ``path`` atomically (temporary file, fsync, rename)."""
    episode.validate()
    path = Path(path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w", libver="latest") as f:
        _write_demo(f.create_group("data"), "demo_0", episode)
        f["data"].attrs["total"] = len(episode)
        f["data"].attrs["env_args"] = json.dumps(episode.meta)
    return path


def _write_demo(data: h5py.Group, name: str, ep: Episode) -> None:
    g = data.create_group(name)
    g.attrs["num_samples"] = len(ep)
    g.attrs["instruction"] = ep.instruction
    g.attrs["meta"] = json.dumps(ep.meta)
    # HDF5 does not checksum attribute values: a CRC of the two text attributes catches a flipped bit.
    g.attrs["text_crc32"] = _text_crc(ep.instruction, g.attrs["meta"])
    img = dict(compression="gzip", compression_opts=4, chunks=(1, *ep.images.shape[1:]), fletcher32=True)
    # A flipped bit fails the read instead of changing a value: fletcher32 checksums every dataset,
    # and the files are written with libver="latest", whose object headers carry checksums too.
    checked = dict(fletcher32=True)
    for key, sl in (("obs", slice(0, -1)), ("next_obs", slice(1, None))):
        g.create_dataset(f"{key}/image", data=ep.images[sl], **img)
        g.create_dataset(f"{key}/state", data=ep.states[sl].astype(np.float32), **checked)
    g.create_dataset("actions", data=ep.actions.astype(np.float32), **checked)
    if ep.expert_actions is not None:
        g.create_dataset("expert_actions", data=ep.expert_actions.astype(np.float32), **checked)
    g.create_dataset("rewards", data=ep.rewards.astype(np.float32), **checked)
    dones = np.zeros(len(ep), dtype=np.uint8)
    if len(ep):
        dones[-1] = 1
    g.create_dataset("dones", data=dones, **checked)
    for k, v in ep.reward_terms.items():
        g.create_dataset(f"reward_terms/{k}", data=np.asarray(v, dtype=np.float32), **checked)
    g.require_group("reward_terms")  # present even when empty, so the reader finds it
    for k, v in ep.flags.items():
        g.create_dataset(f"flags/{k}", data=np.asarray(v, dtype=bool), **checked)
    g.require_group("flags")


def read_episode(path: str | os.PathLike, demo: str = "demo_0") -> Episode:
    """Reads one episode file.

    Raises:
        FileNotFoundError: no such file.
        ValueError: the file is truncated, corrupted or not in this layout.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No episode file at {path}.")
    try:
        with h5py.File(path, "r") as f:
            g = f["data"][demo]
            images = np.concatenate([g["obs/image"][:], g["next_obs/image"][-1:]])
            states = np.concatenate([g["obs/state"][:], g["next_obs/state"][-1:]])
            episode = Episode(
                images=images, states=states, actions=g["actions"][:], rewards=g["rewards"][:],
                reward_terms={k: v[:] for k, v in g["reward_terms"].items()},
                flags={k: v[:] for k, v in g["flags"].items()},
                instruction=str(g.attrs["instruction"]), meta=json.loads(g.attrs["meta"]),
                expert_actions=g["expert_actions"][:] if "expert_actions" in g else None,
            )
            if "text_crc32" in g.attrs and int(g.attrs["text_crc32"]) != _text_crc(g.attrs["instruction"],
                                                                                 g.attrs["meta"]):
                raise ValueError("the instruction/meta attributes fail their CRC-32 check")
    except Exception as err:  # h5py raises OSError, KeyError, RuntimeError, TypeError... on damaged files
        raise ValueError(f"Episode file {path} is corrupted or not a sitcom-gym episode ({err}).") from err
    episode.validate()
    return episode


def read_meta(path: str | os.PathLike, demo: str = "demo_0") -> dict:
    """The ``meta`` dict of one episode file (task, domain, seed, ...) without reading its arrays.

    Raises:
        FileNotFoundError: no such file.
        ValueError: the file is damaged or not in this layout.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"No episode file at {path}.")
    try:
        with h5py.File(path, "r") as f:
            return json.loads(f["data"][demo].attrs["meta"])
    except Exception as err:
        raise ValueError(f"Episode file {path} is corrupted or not a sitcom-gym episode ({err}).") from err


def _text_crc(instruction: str, meta_json: str) -> int:
    return zlib.crc32(f"{instruction}\0{meta_json}".encode("utf-8", "surrogateescape"))


def list_episodes(folder: str | os.PathLike) -> list[Path]:
    """Complete episode files in a dataset folder, in index order (temporary files skipped)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"No dataset folder at {folder}.")
    return sorted(p for p in folder.glob(f"episode_*{SUFFIX}") if p.is_file())


def merge_episodes(folder: str | os.PathLike, out_path: str | os.PathLike) -> Path:
    """Writes every episode of ``folder`` into one robomimic-style HDF5 file, atomically."""
    out_path = Path(out_path)
    with atomic_path(out_path) as tmp, h5py.File(tmp, "w", libver="latest") as f:
        data, total = f.create_group("data"), 0
        for i, p in enumerate(list_episodes(folder)):
            ep = read_episode(p)
            _write_demo(data, f"demo_{i}", ep)
            total += len(ep)
        data.attrs["total"] = total
    return out_path
