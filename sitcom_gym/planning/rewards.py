"""Rewards ``r(I_0, I_l, T)`` that score the final states of candidate rollouts.

- :class:`TaskReward`: the task's dense reward from privileged simulator state (the
  env's own ``reward_terms``: gripper-object gap before the grasp, grasp bonus,
  object-target distance, consecutive grasp, on-target bonus). EnvSim uses it directly.
- :class:`OracleReward`: for imagined (world-model) rollouts, replays each candidate's
  action sequence from the real state on a :class:`~.envsim.SimBackend` and scores it there
  with :class:`TaskReward`. This is how the SITCOM paper reports its world-model numbers, and
  the one declared read of the simulator during world-model planning.
- ``reward="learned"`` (:class:`~.reward_ranker.RankerReward`): a ranker trained on planning
  candidate sets (``trainers/reward_ranker.py``) that reads what a robot has: the object
  estimates of the VLA's object head on the start and final frames, the proprio state, the
  instruction and the plan's gripper commands. No simulator at plan time, as on a real robot.
  Its grasp head decides which candidates hold the source, and the task reward's formula scores
  the perceived state.
- :class:`LearnedReward` (``reward="learned-frame"``, the shipped ``reward_model.pt``): the
  earlier frame + instruction CNN (``trainers/reward_model.py``).
- :class:`EnvReward`: the env's own reward summed (optionally discounted) over each rollout,
  for envs without task reward terms (Gymnasium's MuJoCo envs, dm_control tasks). A candidate
  whose episode terminated earns nothing after its last step.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sitcom_gym.catalog import CHECKPOINT_DIR, SHIPPED_REWARD_MODEL

from .base import Reward, Rollouts, unsealed
from .envsim import SimBackend

DEFAULT_REWARD_MODEL = CHECKPOINT_DIR / SHIPPED_REWARD_MODEL


def task_reward_of(info: dict) -> float:
    """The task reward of one env step's ``info`` (sum of the task's ``reward_terms``)."""
    try:
        terms = info["reward_terms"]
    except (KeyError, TypeError):
        raise ValueError(f"TaskReward needs a WidowX env info with 'reward_terms', got {info!r:.200}.") from None
    return float(sum(terms.values()))


class TaskReward:
    """Privileged task reward of each rollout's final simulator state."""

    reads_observations = False  # only the final infos

    def score(self, rollouts: Rollouts) -> np.ndarray:
        if rollouts.final_infos is None:
            raise ValueError("TaskReward needs simulator rollouts (final_infos); imagined rollouts have none — "
                             "use OracleReward (replays the actions in the simulator) or a learned reward.")
        return np.array([task_reward_of(info) for info in rollouts.final_infos])


class OracleReward:
    """Scores imagined rollouts by replaying their actions in the real simulator.

    The replay runs on a :class:`~.envsim.SimBackend` from the real env's current state (the
    rollouts left it as they found it), inside the env's declared ``unsealed`` block, and
    restores the real state afterwards. Candidates are stepped in lockstep (one
    restore/step/snapshot per candidate per step) without rendering: replay needs no policy
    and no frames (``WidowXEnv.advance``; an env without it is stepped, and renders).
    Planners hand the real env (``Rollouts.real_env``) to rewards that declare
    ``needs_real_env``: this one only.
    """

    needs_real_env = True
    reads_observations = False  # only the actions, replayed

    def score(self, rollouts: Rollouts) -> np.ndarray:
        return np.array([task_reward_of(info) for info in self.replay(rollouts)])

    def replay(self, rollouts: Rollouts) -> list[dict]:
        """Replays each candidate's actions from the real env's state; the real env is restored.

        Args:
            rollouts: with ``real_env``.

        Returns:
            Each candidate's env ``info`` after its last step (or the step its episode ended).

        Raises:
            ValueError: no real env in the rollouts.
            TypeError: an env without simulator snapshots (the message names what is missing).
        """
        env = rollouts.real_env
        if env is None:
            raise ValueError("OracleReward needs the real env in the rollouts (real_env=None).")
        n, horizon = rollouts.actions.shape[:2]
        backend = SimBackend()
        with unsealed(env, "the oracle's scoring replay"):
            backend.start(env, None, n, observe=False)
            try:
                for t in range(horizon):
                    out = backend.step(rollouts.actions[:, t])
                    if out.terminated.all():
                        break
            finally:
                backend.stop()
        return out.infos


class LearnedReward:
    """Scores rollouts' final frames with the frame + instruction CNN (``reward="learned-frame"``).

    Args:
        checkpoint: path of a ``reward_model`` checkpoint (default: the shipped one).
        device: a device name (``sitcom_gym.devices``) or ``torch.device`` the model runs on.
    """

    def __init__(self, checkpoint: str | Path | None = None, device: str = "cpu"):
        from .reward_model import load_reward_model

        self.checkpoint = Path(checkpoint) if checkpoint is not None else DEFAULT_REWARD_MODEL
        self.model = load_reward_model(self.checkpoint, device=device)
        self.image_size = self.model.image_size

    def to(self, device) -> "LearnedReward":
        """Moves the model to ``device`` (a ``torch.device``)."""
        self.model.to(device)
        return self

    def score(self, rollouts: Rollouts) -> np.ndarray:
        if rollouts.final_obs is None or "image" not in rollouts.final_obs:
            raise ValueError("LearnedReward needs the rollouts' final frames (final_obs['image']).")
        images = np.asarray(rollouts.final_obs["image"])
        instructions = rollouts.final_obs.get("instruction") or [rollouts.initial_obs["instruction"]] * len(images)
        return self.model.predict(images, instructions)


class EnvReward:
    """The env's own per-step rewards of each rollout, summed with discount ``discount``.

    Args:
        discount: weight ``discount ** t`` of the reward of step ``t`` (0-based), in (0, 1].
    """

    reads_observations = False  # only the per-step rewards

    def __init__(self, discount: float = 1.0):
        if isinstance(discount, bool) or not isinstance(discount, (int, float, np.number)) \
                or not 0 < discount <= 1:
            raise ValueError(f"discount must be a number in (0, 1], got {discount!r}.")
        self.discount = float(discount)

    def score(self, rollouts: Rollouts) -> np.ndarray:
        if rollouts.rewards is None:
            raise ValueError("EnvReward needs the rollouts' per-step rewards; this backend gives none "
                             "(a WorldModelEnv without a reward_fn).")
        rewards = np.asarray(rollouts.rewards, dtype=np.float64)
        return rewards @ self.discount ** np.arange(rewards.shape[1])


class RecordingReward:
    """Scores with another reward and keeps the last :class:`Rollouts` it was given (``last``).

    For benchmarks and data collection that need what a planner handed its reward (e.g.
    EnvSim's final proprio states), without changing the planner.
    """

    def __init__(self, reward="task"):
        self.reward = make_reward(reward)
        self.needs_real_env = bool(getattr(self.reward, "needs_real_env", False))
        self.reads_observations = bool(getattr(self.reward, "reads_observations", True))
        self.last: Rollouts | None = None

    def score(self, rollouts: Rollouts) -> np.ndarray:
        self.last = rollouts
        return self.reward.score(rollouts)


def _ranker_reward():
    from .reward_ranker import RankerReward

    return RankerReward()


# The shipped settings: privileged task reward, oracle replay, the shipped ranker and frame reward model,
# the env's own reward.
REWARDS = {"task": TaskReward, "oracle": OracleReward, "learned": _ranker_reward, "learned-frame": LearnedReward,
           "env": EnvReward}


def make_reward(reward, device=None) -> Reward:
    """A reward object from a name (see :data:`REWARDS`) or an object with ``score``.

    Args:
        reward: a name of :data:`REWARDS` or an object with ``score(rollouts)`` (returned as it is).
        device: a device name (``sitcom_gym.devices``) a named learned reward's models run on
            (``None``: the CPU); a reward object stays where it is.

    Raises:
        ValueError: unknown name, or a device this machine does not have.
        TypeError: an object without a ``score(rollouts)`` method.
    """
    if isinstance(reward, str):
        if reward not in REWARDS:
            raise ValueError(f"Unknown reward {reward!r}; choose one of {sorted(REWARDS)} or pass an object "
                             f"with score(rollouts).")
        if device is not None:
            from sitcom_gym.devices import resolve_device

            device = resolve_device(device)  # before loading: a missing device fails fast
        made = REWARDS[reward]()
        return made.to(device) if device is not None and callable(getattr(made, "to", None)) else made
    if not callable(getattr(reward, "score", None)):
        raise TypeError(f"reward must be a name or an object with score(rollouts), got {type(reward).__name__}.")
    return reward
