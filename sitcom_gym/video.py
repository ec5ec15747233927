"""Writing frames to mp4 with OpenCV, atomically (temporary name, then rename)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sitcom_gym.atomic import atomic_path


def write_mp4(path: str | os.PathLike, frames, fps: int = 5, scale: int = 1) -> Path:
    """Writes RGB uint8 frames (T, H, W, 3) to an mp4 file.

    Args:
        path: output file (``.mp4``).
        frames: sequence of RGB images of one size.
        fps: frames per second (the envs run at 5 Hz).
        scale: integer upscaling (nearest neighbour) for small frames.

    Raises:
        ValueError: no frames, frames of mixed size, or not RGB uint8.
    """
    import cv2

    frames = [np.asarray(f) for f in frames]
    if not frames:
        raise ValueError(f"No frames to write to {path}.")
    shape = frames[0].shape
    if len(shape) != 3 or shape[2] != 3 or any(f.shape != shape or f.dtype != np.uint8 for f in frames):
        raise ValueError(f"Frames for {path} must all be (H, W, 3) uint8; first is {shape} {frames[0].dtype}.")
    h, w = shape[0] * scale, shape[1] * scale
    with atomic_path(path, suffix=".mp4") as tmp:
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
        if not writer.isOpened():
            raise RuntimeError(f"OpenCV cannot write mp4 video to {tmp}.")
        try:
            for frame in frames:
                if scale != 1:
                    frame = cv2.resize(frame, (w, h), interpolation=cv2.INTER_NEAREST)
                writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
        finally:
            writer.release()
    return Path(path)
