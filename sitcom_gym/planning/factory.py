"""The named planners: Algorithm 1 on each backend, built from what a caller names.

- :class:`EnvSimPlanner`: SITCOM-EnvSim, rollouts in simulator snapshots
  (:class:`~sitcom_gym.planning.envsim.SimBackend`), scored by the task reward by default.
- :class:`WorldModelPlanner`: SITCOM-World-Model, rollouts imagined in a ``WorldModelEnv``
  (:class:`~sitcom_gym.planning.imagined.WorldModelBackend`), scored by oracle replay by default;
  it plans with the real env sealed.

The top of the planning package: it imports the backends, the rewards and the algorithms.
"""

from __future__ import annotations

from .envsim import SimBackend
from .imagined import WorldModelBackend, check_reward_frames, make_world_model_env
from .policy_guided import PolicyGuidedPlanner
from .rewards import make_reward


class EnvSimPlanner(PolicyGuidedPlanner):
    """SITCOM-EnvSim: Algorithm 1 with rollouts in simulator snapshots.

    Args:
        reward: a :class:`~sitcom_gym.planning.base.Reward`, or a name of
            :data:`~sitcom_gym.planning.rewards.REWARDS`: ``"task"`` (privileged task reward,
            default), ``"env"`` (the env's own reward summed over the rollout), ``"learned"``
            (the shipped ranker's simulator-free reward), ...
        workers: number of worker processes for the simulator steps (0: in-process).
        rollout_temperature: the policy's sampling temperature after each rollout's first
            action (0, default: greedy, Algorithm 1).
    """

    def __init__(self, reward="task", workers: int = 0, rollout_temperature: float = 0.0):
        super().__init__(SimBackend(workers), reward, rollout_temperature)

    @property
    def workers(self) -> int:
        return self.backend.workers


class WorldModelPlanner(PolicyGuidedPlanner):
    """SITCOM-World-Model: Algorithm 1 with rollouts imagined in a ``WorldModelEnv``.

    One rollout step is one batched forward pass of the dynamics model and one batched
    policy call (``horizon`` of each, never ``n x horizon``). The real env is sealed while it
    plans; only the oracle's scoring replay reads the simulator.

    Args:
        world_model_env: the ``WorldModelEnv``.
        reward: ``"oracle"`` (replay in the simulator, default), ``"learned"`` or a reward object.
        rollout_temperature: the policy's sampling temperature after each rollout's first
            action (0, default: greedy, Algorithm 1).
    """

    def __init__(self, world_model_env, reward="oracle", rollout_temperature: float = 0.0):
        super().__init__(WorldModelBackend(world_model_env), reward, rollout_temperature)

    @property
    def world_model_env(self):
        return self.backend.world_model_env

    @classmethod
    def for_env(cls, env, world_model=None, reward="oracle", rollout_temperature: float = 0.0) -> "WorldModelPlanner":
        """Builds the planner for a real env, checking frame sizes of world and reward model."""
        reward = make_reward(reward)
        check_reward_frames(reward, env)
        return cls(make_world_model_env(env, world_model), reward, rollout_temperature)
