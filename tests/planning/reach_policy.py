"""A tiny observation-only policy implementing the Policy protocol (for planning tests)."""

import numpy as np


class ReachPolicy:
    """Moves the end effector toward a fixed point (from obs['state']); samples add Gaussian noise.

    Greedy = ``sample(..., temperature=0)`` = ``act``; implements the Policy protocol.
    """

    def __init__(self, goal=(0.3, -0.1, 0.05), seed=0):
        self.goal = np.asarray(goal, np.float32)
        self.rng = np.random.default_rng(seed)
        self.calls = 0

    def _greedy(self, states):
        delta = np.clip(self.goal - states[:, :3], -0.05, 0.05)
        out = np.zeros((len(states), 7), np.float32)
        out[:, :3] = delta
        out[:, 6] = np.where(np.linalg.norm(self.goal - states[:, :3], axis=1) < 0.02, -1.0, 1.0)
        return out

    def act(self, obs):
        return self._greedy(np.asarray(obs["state"])[None])[0]

    def sample(self, obs_batch, temperature=1.0):
        self.calls += 1
        out = self._greedy(np.asarray(obs_batch["state"]))
        if temperature > 0:
            out[:, :6] += self.rng.normal(0, 0.02 * temperature, (len(out), 6)).astype(np.float32)
        return np.clip(out, -1, 1).astype(np.float32)

    def reset(self):
        pass


class NoisyReachPolicy:
    """A deliberately bad observation-only policy: steer the gripper to ``goal``, plus large noise.

    The noise is part of the policy (it is drawn at every call, greedy or not), so its
    candidates differ and every rollout is one more draw of the same bad policy.
    """

    action_shape = (7,)

    def __init__(self, goal=(0.3, 0.0, 0.05), noise=0.05, seed=0):
        self.goal, self.noise = np.asarray(goal, np.float32), float(noise)
        self.seed(seed)

    def seed(self, seed):
        self.rng = np.random.default_rng(seed)

    def sample(self, obs_batch, temperature=1.0):
        states = np.asarray(obs_batch["state"])
        out = np.zeros((len(states), 7), np.float32)
        out[:, :3] = np.clip(self.goal - states[:, :3], -0.02, 0.02) + self.rng.normal(0, self.noise, (len(states), 3))
        out[:, :3] = np.clip(out[:, :3], -0.05, 0.05)
        out[:, 6] = 1.0  # open: reaching only
        return out

    def act(self, obs):
        return self.sample({"state": np.asarray(obs["state"])[None]})[0]

    def reset(self):
        pass
