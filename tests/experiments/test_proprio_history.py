"""experiments/proprio_history.py: the fits see the history a lagging controller leaves, and a tiny run."""

import json

import numpy as np
import pytest
import torch

from experiments import proprio_history as bench


def _lagging_episode(seed: int, steps: int = 12):
    """The state moves by half this action and half the previous one: (state, action) cannot tell."""
    from sitcom_gym.data.episodes import Episode

    rng = np.random.default_rng(seed)
    actions = rng.uniform(-0.02, 0.02, (steps, 7)).astype(np.float32)
    states = np.zeros((steps + 1, 7), np.float32)
    for t in range(steps):
        previous = actions[t - 1] if t else np.zeros(7, np.float32)
        states[t + 1] = states[t] + 0.5 * actions[t] + 0.5 * previous
    return Episode(images=rng.integers(0, 256, (steps + 1, 16, 16, 3), dtype=np.uint8), states=states,
                   actions=actions, rewards=np.zeros(steps, np.float32), reward_terms={"dense": np.zeros(steps, np.float32)},
                   flags={"is_success": np.zeros(steps, bool)}, instruction="move", meta={"seed": seed, "success": False})


def test_transitions_pair_each_step_with_the_one_before():
    from sitcom_gym.world_model.data import EpisodeArrays

    episode = _lagging_episode(0, steps=4)
    data = EpisodeArrays([episode.images], [episode.states], [episode.actions], ["a"], [False])
    rows = bench.transitions(data)
    assert len(rows["state"]) == 3  # steps 1..3: step 0 has no previous step
    np.testing.assert_array_equal(rows["episode"], 0)
    assert "image" not in bench.transitions(data, images=False)
    np.testing.assert_array_equal(rows["prev_action"], episode.actions[:3])
    np.testing.assert_array_equal(rows["prev_change"], np.diff(episode.states, axis=0)[:3])
    np.testing.assert_array_equal(rows["change"], np.diff(episode.states, axis=0)[1:])
    np.testing.assert_array_equal(rows["image"], episode.images[1:4])


def _tracking_episode(seed: int, steps: int = 12):
    """The end effector follows its controller target with inertia: the change is 0.3 of the gap to the
    target plus 0.4 of the previous change, so one previous step does not hold the whole lag."""
    from sitcom_gym.data.episodes import Episode

    rng = np.random.default_rng(seed)
    actions = rng.uniform(-0.01, 0.01, (steps, 7)).astype(np.float32)
    states = np.zeros((steps + 1, 7), np.float64)
    states[0, :3] = [0.3, 0.0, 0.15]  # far inside the workspace: no clip in 12 small steps
    target, change = states[0, :3].copy(), np.zeros(3)
    for t in range(steps):
        target = target + actions[t, :3]
        change = 0.3 * (target - states[t, :3]) + 0.4 * change
        states[t + 1, :3] = states[t, :3] + change
    return Episode(images=rng.integers(0, 256, (steps + 1, 16, 16, 3), dtype=np.uint8),
                   states=states.astype(np.float32), actions=actions, rewards=np.zeros(steps, np.float32),
                   reward_terms={"dense": np.zeros(steps, np.float32)}, flags={"is_success": np.zeros(steps, bool)},
                   instruction="move", meta={"seed": seed, "success": False})


def test_only_the_target_fit_explains_a_tracking_controller(tmp_path):
    from sitcom_gym.data.episodes import write_episode

    for i in range(8):
        write_episode(tmp_path / "data" / f"episode_{i:06d}.hdf5", _tracking_episode(i))
    report = bench.main(["--world-model", "", "--data-dirs", str(tmp_path / "data"), "--holdout-every", "4",
                         "--out", str(tmp_path / "out")])
    rows = report["rows"]
    assert rows["least squares with the previous step and the controller's target"]["ee_mm"] < 1e-2
    assert rows["least squares with the previous action and state change"]["ee_mm"] > 0.1
    gap = report["gaps"]["least squares with the previous step and the controller's target - "
                         "least squares with the previous action and state change"]
    assert gap["ee_mm"] < -0.1


def test_a_tiny_run_finds_the_history_the_lag_needs(tmp_path):
    from sitcom_gym.checkpoint_io import save_checkpoint
    from sitcom_gym.data.episodes import write_episode
    from sitcom_gym.world_model import ConvDynamicsModel, ConvFiLMConfig

    for i in range(8):
        write_episode(tmp_path / "data" / f"episode_{i:06d}.hdf5", _lagging_episode(i))
    model = ConvDynamicsModel(ConvFiLMConfig(image_size=16, patch_size=8, channels=8,
                                             encoder_blocks=1, middle_blocks=1, decoder_blocks=1, cond_dim=8))
    save_checkpoint(tmp_path / "wm.pt", model.checkpoint_state())
    report = bench.main(["--world-model", str(tmp_path / "wm.pt"), "--data-dirs", str(tmp_path / "data"),
                         "--holdout-every", "4", "--out", str(tmp_path / "out")])
    rows = report["rows"]
    assert rows["least squares with the previous action and state change"]["ee_mm"] < 1e-3  # exact with history (float32 states)
    assert rows["least squares on (state, action)"]["ee_mm"] > 1.0  # the lag's half is unexplained
    # the untrained model predicts no change, as the rule does
    assert rows[f"world model {tmp_path / 'wm.pt'}"]["ee_mm"] == pytest.approx(rows["no change"]["ee_mm"], rel=1e-4)
    assert report["heldout_transitions"] == 2 * 11 and report["heldout_episodes"] == 2  # files 0 and 4 of eight
    assert rows["no change"]["ee_mm_stderr"] > 0
    gap = report["gaps"]["least squares on (state, action) - least squares with the previous action and state change"]
    assert gap["ee_mm"] == pytest.approx(rows["least squares on (state, action)"]["ee_mm"], abs=1e-3)
    assert report["gaps"]["world model - least squares with the previous action and state change"]["ee_mm"] > 1.0
    assert json.loads((tmp_path / "out" / "results.json").read_text())["rows"] == rows
    assert "| commanded translation |" in (tmp_path / "out" / "results.md").read_text()
