"""Synthetic observations for the policy tests."""

import numpy as np


def make_obs(n=None, size=64, seed=0, instruction="put carrot on plate"):
    rng = np.random.default_rng(seed)
    if n is None:
        return {"image": rng.integers(0, 256, (size, size, 3), dtype=np.uint8), "instruction": instruction,
                "state": rng.normal(size=7).astype(np.float32)}
    return {"image": rng.integers(0, 256, (n, size, size, 3), dtype=np.uint8), "instruction": [instruction] * n,
            "state": rng.normal(size=(n, 7)).astype(np.float32)}


def repeat_obs(obs, n):
    """The same observation n times (a planner's n candidates)."""
    return {"image": np.repeat(obs["image"][None], n, 0), "instruction": [obs["instruction"]] * n,
            "state": np.repeat(obs["state"][None], n, 0)}
