"""``import:`` proposal-policy factories for the eval tests (importable as ``proposers``)."""

import numpy as np


def observation_only(env):
    """A legitimate proposer: reads only the action space, acts on observations."""
    high = np.asarray(env.action_space.high, np.float32)
    return lambda obs: np.clip(np.r_[obs["state"][:3] * 0, 0, 0, 0, 1].astype(np.float32), -high, high)


class _Oracle:
    privileged = True

    def act(self, obs):
        return np.zeros(7, np.float32)


def declared_privileged(env):
    """Touches nothing but returns a policy that says it reads the simulator."""
    return _Oracle()
