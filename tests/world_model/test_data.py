"""world_model.data: which episode files each split reads."""

from pathlib import Path

import numpy as np
import pytest

from sitcom_gym.catalog import HISTORY_DIM, PREVIOUS_STEP_DIM
from sitcom_gym.data.episodes import Episode, write_episode
from sitcom_gym.envs.base import ACTION_HIGH, ACTION_LOW
from sitcom_gym.envs.scene import WORKSPACE_HIGH, WORKSPACE_LOW
from sitcom_gym.world_model.data import EpisodeArrays, dataset_files


def _episode(seed: int) -> Episode:
    return Episode(images=np.zeros((3, 8, 8, 3), np.uint8), states=np.zeros((3, 7), np.float32),
                   actions=np.zeros((2, 7), np.float32), rewards=np.zeros(2, np.float32),
                   reward_terms={"dense": np.zeros(2, np.float32)}, flags={"is_success": np.zeros(2, bool)},
                   instruction="move", meta={"seed": seed, "success": False})


def test_splits_and_a_held_out_split_that_holds_nothing(tmp_path):
    for i in range(4):
        write_episode(tmp_path / f"episode_{i:06d}.hdf5", _episode(i))
    held = dataset_files([tmp_path], 2, "heldout")
    assert [Path(p).name for p in held] == ["episode_000001.hdf5", "episode_000003.hdf5"]
    assert len(dataset_files([tmp_path], 2, "train")) == 2
    assert len(dataset_files([tmp_path], 0, "train")) == 4  # 0 holds nothing out
    with pytest.raises(ValueError, match="holdout_every 0 holds no episode out"):
        dataset_files([tmp_path], 0, "heldout")
    with pytest.raises(ValueError, match="'test'"):
        dataset_files([tmp_path], 2, "test")


def test_history_is_the_step_before_each_window():
    states = np.arange(4 * 7, dtype=np.float32).reshape(4, 7) ** 2 / 100
    actions = np.arange(3 * 7, dtype=np.float32).reshape(3, 7) / 10
    data = EpisodeArrays([np.zeros((4, 8, 8, 3), np.uint8)], [states], [actions], ["e"], [False])
    history = data.history(np.array([[0, 0], [0, 2]]))
    # a window that starts the episode: no previous step, and the controller holds the reset pose
    np.testing.assert_array_equal(history[0], np.zeros(HISTORY_DIM))
    np.testing.assert_array_equal(history[1][:PREVIOUS_STEP_DIM], np.r_[actions[1], states[2] - states[1]])
    # the target: the reset position moved by each translation (clipped to the action bounds), then
    # clipped to the workspace, minus where the end effector is at the window's start
    target = states[0, :3].copy()
    for action in actions[:2]:
        target = np.clip(target + np.clip(action[:3], ACTION_LOW[:3], ACTION_HIGH[:3]), WORKSPACE_LOW, WORKSPACE_HIGH)
    np.testing.assert_allclose(history[1][PREVIOUS_STEP_DIM:], target - states[2, :3], atol=1e-6)
