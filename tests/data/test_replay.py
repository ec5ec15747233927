"""Privileged labels by replay: object positions follow the recorded episode, bad episodes fail."""

import dataclasses

import numpy as np
import pytest

from sitcom_gym.data import replay
from sitcom_gym.data.episodes import write_episode
from sitcom_gym.data.record import record_episode
from sitcom_gym.envs import WidowXEnv
from sitcom_gym.envs.expert import ScriptedExpert


@pytest.fixture(scope="module")
def recorded():
    """A 24-step expert episode with its true object positions, read from the env as it ran."""
    env = WidowXEnv("put_carrot_on_plate", domain="bridge", image_size=32)
    expert = ScriptedExpert(env, noise=0.05, seed=3)
    truth = []

    def act(obs):
        truth.append(replay.current_object_positions(env))
        return expert.act(obs)

    from gymnasium.wrappers import TimeLimit

    episode = record_episode(TimeLimit(env, 24), act, seed=11, meta={"task": "put_carrot_on_plate", "domain": "bridge"})
    truth.append(replay.current_object_positions(env))
    env.close()
    return episode, np.asarray(truth, np.float32)


def test_replay_gives_the_positions_seen_while_recording(recorded):
    episode, truth = recorded
    positions = replay.object_positions(episode)
    assert positions.shape == (len(episode) + 1, 6) and positions.dtype == np.float32
    np.testing.assert_array_equal(positions, truth)
    assert np.linalg.norm(positions[-1, :3] - positions[0, :3]) > 0.01  # the expert moved the carrot


def test_replay_of_altered_actions_is_refused(recorded):
    episode, _ = recorded
    actions = episode.actions.copy()
    actions[2, :3] = [0.05, 0.05, 0.05]
    with pytest.raises(ValueError, match="does not reproduce its states"):
        replay.object_positions(dataclasses.replace(episode, actions=actions))


def test_replay_needs_task_domain_and_seed(recorded):
    episode, _ = recorded
    with pytest.raises(ValueError, match=r"lacks \['domain'\]"):
        replay.object_positions(dataclasses.replace(episode, meta={"task": "put_carrot_on_plate", "seed": 11}))


def test_cache_is_written_and_reused(recorded, tmp_path, monkeypatch):
    episode, truth = recorded
    path = write_episode(tmp_path / "episode_0.hdf5", episode)
    np.testing.assert_array_equal(replay.cached_object_positions(path, episode), truth)
    assert (tmp_path / replay.CACHE_NAME).exists()

    def no_replay(_):
        raise AssertionError("replayed although cached")

    monkeypatch.setattr(replay, "object_positions", no_replay)
    np.testing.assert_array_equal(replay.cached_object_positions(path, episode), truth)


def test_cache_file_is_read_once_and_reread_after_another_writer(recorded, tmp_path, monkeypatch):
    import os

    episode, truth = recorded
    path = write_episode(tmp_path / "episode_0.hdf5", episode)
    replay.cached_object_positions(path, episode)  # writes the cache
    replay._LOADED_CACHES.clear()  # as a fresh process
    loads = []
    real_load = np.load
    monkeypatch.setattr(np, "load", lambda *a, **k: loads.append(a[0]) or real_load(*a, **k))
    for _ in range(5):
        np.testing.assert_array_equal(replay.cached_object_positions(path, episode), truth)
    assert len(loads) == 1

    # Another process adds an entry: the changed file is read again and its entry is used.
    cache_file = tmp_path / replay.CACHE_NAME
    with real_load(cache_file) as stored:
        entries = {k: stored[k] for k in stored.files}
    other = write_episode(tmp_path / "episode_1.hdf5", episode)
    np.savez(cache_file, **entries, **{other.name: truth + 1.0})
    stat = cache_file.stat()
    os.utime(cache_file, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    def no_replay(_):
        raise AssertionError("replayed although another writer cached it")

    monkeypatch.setattr(replay, "object_positions", no_replay)
    np.testing.assert_array_equal(replay.cached_object_positions(other, episode), truth + 1.0)
    assert len(loads) == 2


def test_replay_renders_only_the_reset_frame(recorded, monkeypatch):
    episode, truth = recorded
    renders = []
    real_render = WidowXEnv._render
    monkeypatch.setattr(WidowXEnv, "_render", lambda self: renders.append(1) or real_render(self))
    np.testing.assert_array_equal(replay.object_positions(episode), truth)
    assert len(renders) == 1  # reset's observation; the 24 replayed steps render nothing


@pytest.mark.parametrize("workers", [1, 2])
def test_fill_caches_replays_each_missing_episode_once(recorded, tmp_path, monkeypatch, workers):
    episode, truth = recorded
    paths = [write_episode(tmp_path / f"episode_{i}.hdf5", episode) for i in range(3)]
    replay.cached_object_positions(paths[0], episode)  # already cached: not replayed again
    assert replay.fill_caches([tmp_path], workers=workers) == {str(tmp_path): 2}
    with np.load(tmp_path / replay.CACHE_NAME) as stored:
        assert sorted(stored.files) == sorted(p.name for p in paths)
        for p in paths:
            np.testing.assert_array_equal(stored[p.name], truth)
    assert replay.fill_caches([tmp_path], workers=workers) == {str(tmp_path): 0}

    def no_replay(_):
        raise AssertionError("replayed although filled")

    monkeypatch.setattr(replay, "object_positions", no_replay)
    np.testing.assert_array_equal(replay.cached_object_positions(paths[2], episode), truth)


def test_fill_caches_bad_input(tmp_path):
    with pytest.raises(ValueError, match="workers must be an int >= 1, got 0"):
        replay.fill_caches([tmp_path], workers=0)
    with pytest.raises(FileNotFoundError, match="missing_folder"):
        replay.fill_caches([tmp_path / "missing_folder"])
    assert replay.main([str(tmp_path / "missing_folder")]) == 2
