"""``import:`` targets for the policy-factory tests (importable as ``import_targets``)."""

import numpy as np


def constant(env):
    """A function obs -> action: a small fixed move with the gripper open."""
    return lambda obs: np.array([0.01, 0, 0, 0, 0, 0, 1], np.float32)


def reads_the_simulator(env):
    """Reads the true state while building its policy."""
    env.unwrapped.object_poses()
    return constant(env)


class _Oracle:
    privileged = True

    def act(self, obs):
        return np.zeros(7, np.float32)


def declared_privileged(env):
    """Touches nothing but returns a policy that says it reads the simulator."""
    return _Oracle()


class _Stateful:
    def __init__(self):
        self.resets = 0

    def act(self, obs):
        return np.zeros(7, np.float32)

    def reset(self):
        self.resets += 1


def stateful(env):
    """An object with act and reset (no sample)."""
    return _Stateful()
