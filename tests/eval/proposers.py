"""``import:`` proposal-policy factories for the eval tests (importable as ``proposers``); the
privileged ones are in ``tests/policies/import_targets.py``."""

import numpy as np


def observation_only(env):
    """A legitimate proposer: reads only the action space, acts on observations."""
    high = np.asarray(env.action_space.high, np.float32)
    return lambda obs: np.clip(np.r_[obs["state"][:3] * 0, 0, 0, 0, 1].astype(np.float32), -high, high)

