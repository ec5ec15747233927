"""Recording the real steps of an episode as an :class:`Episode`: a policy acting alone, or a
planning wrapper (SITCOM) executing its chosen plans."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from .episodes import FLAGS, Episode


class EpisodeRecorder(gym.Wrapper):
    """Keeps every real step taken through it since the last ``reset``, read back by :meth:`episode`.

    Put it under a wrapper that takes several real steps per step of its own: under
    :class:`~sitcom_gym.wrapper.SITCOM` it records the executed plans, while the planning rollouts
    run on ``env.unwrapped`` (or in a world model) and never pass through it.

    Args:
        env: a WidowX env (with its TimeLimit, as from ``gym.make``): observations with
            ``image``, ``state`` and ``instruction``, infos with ``reward_terms`` and the success flags.
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self._steps = None

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._steps = {"images": [obs["image"]], "states": [obs["state"]], "actions": [], "rewards": [],
                       "terms": [], "flags": [], "instruction": obs["instruction"]}
        return obs, info

    def step(self, action):
        if self._steps is None:
            raise RuntimeError("Call reset() before step().")
        action = np.asarray(action, dtype=np.float32)
        obs, reward, terminated, truncated, info = self.env.step(action)
        steps = self._steps
        steps["images"].append(obs["image"])
        steps["states"].append(obs["state"])
        steps["actions"].append(action)
        steps["rewards"].append(reward)
        steps["terms"].append(info["reward_terms"])
        steps["flags"].append({k: bool(info[k]) for k in FLAGS})
        return obs, reward, terminated, truncated, info

    def episode(self, meta: dict | None = None) -> Episode:
        """The steps since the last ``reset`` as an episode; ``meta`` gains ``success`` and
        ``partial_success`` (and ``seed``, when given there)."""
        steps = self._steps
        if not steps or not steps["actions"]:
            raise RuntimeError("No step was recorded since the last reset().")
        terms, flags = steps["terms"], steps["flags"]
        episode = Episode(
            images=np.stack(steps["images"]), states=np.stack(steps["states"]).astype(np.float32),
            actions=np.stack(steps["actions"]), rewards=np.asarray(steps["rewards"], np.float32),
            reward_terms={k: np.array([t[k] for t in terms], np.float32) for k in terms[0]},
            flags={k: np.array([f[k] for f in flags]) for k in FLAGS},
            instruction=steps["instruction"], meta=dict(meta or {}),
        )
        episode.meta["success"] = episode.success
        episode.meta["partial_success"] = bool(episode.flags["partial_success"][-1])
        return episode


def record_episode(env, act, seed: int, meta: dict | None = None, reset=None, label=None,
                   label_executed: float = 0.0, rng: np.random.Generator | None = None) -> Episode:
    """Runs ``act(obs) -> action`` in ``env`` from ``reset(seed=seed)`` until the episode ends.

    Args:
        env: a WidowX env (with its TimeLimit, as from ``gym.make``).
        act: callable mapping an observation to an action.
        seed: reset seed.
        meta: extra metadata stored with the episode.
        reset: called after ``env.reset`` (e.g. a stateful policy's ``reset``).
        label: DAgger's labeller, ``obs -> action`` for the state before each step (e.g. a
            :class:`~sitcom_gym.envs.expert.StateFeedbackExpert`); its actions go to ``expert_actions``.
        label_executed: with ``label``, the probability that a step executes the label instead of
            ``act``'s action (DAgger's beta), drawn from ``rng``.
        rng: the draws of ``label_executed``.
    """
    if not 0.0 <= label_executed <= 1.0:
        raise ValueError(f"label_executed must be a probability in [0, 1], got {label_executed!r}.")
    if label_executed > 0 and (label is None or rng is None):
        raise ValueError("label_executed > 0 executes labels: pass label and rng.")
    recorder = EpisodeRecorder(env)
    obs, _ = recorder.reset(seed=seed)
    if reset is not None:
        reset()
    labels, done = [], False
    while not done:
        action = act(obs)
        if label is not None:
            labels.append(np.asarray(label(obs), np.float32))
            if label_executed > 0 and rng.random() < label_executed:
                action = labels[-1]
        obs, _, terminated, truncated, _ = recorder.step(action)
        done = terminated or truncated
    episode = recorder.episode(dict(meta or {}, seed=int(seed)))
    if label is not None:
        episode.expert_actions = np.stack(labels)
    return episode


def record_planned_episode(planning_env: gym.Wrapper, seed: int, meta: dict | None = None) -> Episode:
    """Runs a planning wrapper (``step(None)`` plans and executes) from ``reset(seed=seed)`` until the
    episode ends, and returns the real steps it executed.

    Args:
        planning_env: e.g. ``SITCOM(EpisodeRecorder(env), policy, ...)``; an
            :class:`EpisodeRecorder` must sit somewhere below it.
        seed: reset seed (SITCOM also seeds its policy's sampler with it).
        meta: extra metadata stored with the episode.
    """
    recorder = planning_env
    while not isinstance(recorder, EpisodeRecorder):
        if not isinstance(recorder, gym.Wrapper):
            raise TypeError(f"{type(planning_env).__name__} has no EpisodeRecorder below it to record its steps.")
        recorder = recorder.env
    planning_env.reset(seed=seed)
    done = False
    while not done:
        _, _, terminated, truncated, _ = planning_env.step(None)
        done = terminated or truncated
    return recorder.episode(dict(meta or {}, seed=int(seed)))
