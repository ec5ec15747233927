"""Running one episode of a policy in an env and recording it as an :class:`Episode`."""

from __future__ import annotations

import numpy as np

from .episodes import FLAGS, Episode


def record_episode(env, act, seed: int, meta: dict | None = None, reset=None) -> Episode:
    """Runs ``act(obs) -> action`` in ``env`` from ``reset(seed=seed)`` until the episode ends.

    Args:
        env: a WidowX env (with its TimeLimit, as from ``gym.make``).
        act: callable mapping an observation to an action.
        seed: reset seed.
        meta: extra metadata stored with the episode.
        reset: called after ``env.reset`` (e.g. a stateful policy's ``reset``).
    """
    obs, info = env.reset(seed=seed)
    if reset is not None:
        reset()
    images, states = [obs["image"]], [obs["state"]]
    actions, rewards, terms, flags = [], [], [], []
    done = False
    while not done:
        action = np.asarray(act(obs), dtype=np.float32)
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        images.append(obs["image"])
        states.append(obs["state"])
        actions.append(action)
        rewards.append(reward)
        terms.append(info["reward_terms"])
        flags.append({k: bool(info[k]) for k in FLAGS})
    episode = Episode(
        images=np.stack(images), states=np.stack(states).astype(np.float32),
        actions=np.stack(actions).astype(np.float32), rewards=np.asarray(rewards, np.float32),
        reward_terms={k: np.array([t[k] for t in terms], np.float32) for k in terms[0]},
        flags={k: np.array([f[k] for f in flags]) for k in FLAGS},
        instruction=obs["instruction"], meta=dict(meta or {}, seed=int(seed)),
    )
    episode.meta["success"] = episode.success
    episode.meta["partial_success"] = bool(episode.flags["partial_success"][-1])
    return episode
