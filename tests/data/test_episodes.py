"""The HDF5 episode format: round trip, atomic writes, clear errors on bad files."""

import h5py
import numpy as np
import pytest

from sitcom_gym.data.episodes import (Episode, list_episodes, merge_episodes, read_episode, write_episode)


def make_episode(t=4, seed=0):
    rng = np.random.default_rng(seed)
    flags = {k: np.zeros(t, bool) for k in ("is_success", "is_grasped", "consecutive_grasp", "partial_success",
                                            "moved_correct_obj")}
    flags["is_success"][-1] = True
    return Episode(images=rng.integers(0, 255, (t + 1, 8, 8, 3), dtype=np.uint8),
                   states=rng.normal(size=(t + 1, 7)).astype(np.float32),
                   actions=rng.normal(size=(t, 7)).astype(np.float32), rewards=rng.normal(size=t).astype(np.float32),
                   reward_terms={"reach": rng.normal(size=t).astype(np.float32)}, flags=flags,
                   instruction="put carrot on plate", meta={"task": "put_carrot_on_plate", "seed": seed})


def test_round_trip(tmp_path):
    ep = make_episode()
    path = write_episode(tmp_path / "episode_a.hdf5", ep)
    back = read_episode(path)
    for field in ("images", "states", "actions", "rewards"):
        np.testing.assert_array_equal(getattr(back, field), getattr(ep, field))
    np.testing.assert_array_equal(back.reward_terms["reach"], ep.reward_terms["reach"])
    assert back.success and back.instruction == ep.instruction and back.meta == ep.meta
    with h5py.File(path) as f:  # robomimic layout
        assert f["data/demo_0/obs/image"].shape == (4, 8, 8, 3)
        np.testing.assert_array_equal(f["data/demo_0/next_obs/image"][0], ep.images[1])
        assert list(f["data/demo_0/dones"][:]) == [0, 0, 0, 1]
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind
    assert back.expert_actions is None


def test_expert_labels_round_trip_and_must_match_the_actions(tmp_path):
    ep = make_episode()
    ep.expert_actions = ep.actions[::-1] + 0.5
    back = read_episode(write_episode(tmp_path / "episode_a.hdf5", ep))
    np.testing.assert_array_equal(back.expert_actions, ep.expert_actions)
    np.testing.assert_array_equal(back.actions, ep.actions)
    ep.expert_actions = ep.actions[:-1]
    with pytest.raises(ValueError, match="expert_actions has 3 entries, expected 4"):
        write_episode(tmp_path / "episode_b.hdf5", ep)


def test_merge_and_listing_skip_temporary_files(tmp_path):
    for i in range(3):
        write_episode(tmp_path / f"episode_{i:06d}.hdf5", make_episode(seed=i))
    (tmp_path / ".episode_000003.hdf5.tmp99").write_bytes(b"half")
    assert [p.name for p in list_episodes(tmp_path)] == [f"episode_{i:06d}.hdf5" for i in range(3)]
    merged = merge_episodes(tmp_path, tmp_path / "all.h5")
    with h5py.File(merged) as f:
        assert sorted(f["data"]) == ["demo_0", "demo_1", "demo_2"] and f["data"].attrs["total"] == 12
    np.testing.assert_array_equal(read_episode(merged, demo="demo_2").actions, make_episode(seed=2).actions)


def test_inconsistent_episode_is_rejected_before_writing(tmp_path):
    ep = make_episode()
    ep.rewards = ep.rewards[:-1]
    with pytest.raises(ValueError, match="rewards has 3 entries, expected 4"):
        write_episode(tmp_path / "episode_bad.hdf5", ep)
    assert not any(tmp_path.iterdir())


def test_bad_files_give_clear_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="No episode file"):
        read_episode(tmp_path / "missing.hdf5")
    path = write_episode(tmp_path / "episode_a.hdf5", make_episode())
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="corrupted"):
        read_episode(path)
    with pytest.raises(FileNotFoundError, match="No dataset folder"):
        list_episodes(tmp_path / "nope")


def test_episode_without_reward_terms_round_trips(tmp_path):
    ep = make_episode()
    ep.reward_terms = {}
    back = read_episode(write_episode(tmp_path / "episode_a.hdf5", ep))
    assert back.reward_terms == {} and back.success
