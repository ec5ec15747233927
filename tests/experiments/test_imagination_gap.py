"""experiments/imagination_gap.py on a tiny untrained world model (it copies its input frame)."""

import json

import numpy as np
import pytest
import torch

from experiments import imagination_gap as gap


@pytest.fixture(scope="module")
def copy_model_path(tmp_path_factory):
    from sitcom_gym.checkpoint_io import save_checkpoint
    from sitcom_gym.world_model import ConvDynamicsModel, ConvFiLMConfig

    torch.manual_seed(0)
    model = ConvDynamicsModel(ConvFiLMConfig(patch_size=8, channels=8, encoder_blocks=1,
                                             middle_blocks=1, decoder_blocks=1, cond_dim=8))
    path = tmp_path_factory.mktemp("wm") / "model.pt"
    save_checkpoint(path, model.checkpoint_state())
    return path


def test_gap_on_a_copying_model(copy_model_path, tmp_path):
    with torch.inference_mode(False):
        report = gap.main(["--world-model", str(copy_model_path), "--tasks", "PutCarrotOnPlate",
                           "--states-per-task", "2", "--num-candidates", "2", "--horizon", "3",
                           "--closed-loop-seeds", "1", "--out", str(tmp_path)])
    task = report["tasks"]["PutCarrotOnPlate"]
    assert task["decisions"] == 2
    # Step 1 runs the same first action in both plans from the same state: no regret, same pick.
    assert task["candidate_regret"][0] == 0.0 and task["decision_regret"][0] == 0.0
    assert np.all(np.asarray(task["_raw"]["same_pick"])[:, 0] == 1.0)
    # The untrained model keeps the start frame and state, so its end-effector lags the real one.
    assert task["ee_cm"][0] > 0.0 and all(np.isfinite(task["ee_cm"]))
    # ... and so its frames differ from the rendered ones, by a mean pixel error within 0-255.
    assert len(task["frame_mae"]) == 3 and all(0.0 < e < 255.0 for e in task["frame_mae"])
    assert len(task["action_mm"]) == 3 and task["closed_loop"]["episodes"] == 1
    # The first action is shared and replayed in the simulator: at l=1 both plan sets score alike.
    assert task["imagined_spread"][0] == pytest.approx(task["spread"][0])
    assert min(task["imagined_spread"]) >= 0.0
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["tasks"]["PutCarrotOnPlate"]["decisions"] == 2
    assert "| 3 |" in (tmp_path / "results.md").read_text()
    # one start state from each of the two default start episodes, greedy then T=1
    assert report["start_episodes"] == 2
    assert task["_raw"]["episode"] == [0, 1] and task["_raw"]["start_temperature"] == [0.0, 1.0]
    assert report["all"]["ci95_min_episodes"] == 1
    assert "only 1 episodes in a task's greedy or T=1 half: too narrow" in (tmp_path / "results.md").read_text()


SMALL_RUN = ["--tasks", "PutCarrotOnPlate", "--states-per-task", "2", "--num-candidates", "3", "--horizon", "3",
             "--closed-loop-seeds", "0"]


def test_noisy_simulator_controls(copy_model_path, tmp_path):
    with torch.inference_mode(False):
        plain = gap.main(["--world-model", str(copy_model_path), *SMALL_RUN])
        report = gap.main(["--world-model", str(copy_model_path), *SMALL_RUN, "--noisy-sim", "0", "60",
                           "--blurred-sim", "1.5", "--out", str(tmp_path)])
    task, pooled = report["tasks"]["PutCarrotOnPlate"], report["all"]
    # The controls draw from their own streams: the decisions are those of a run without them.
    for key in ("decision_regret", "same_pick", "spread"):
        assert task["_raw"][key] == plain["tasks"]["PutCarrotOnPlate"]["_raw"][key]
    assert task["frame_mae"] == plain["tasks"]["PutCarrotOnPlate"]["frame_mae"]
    # Sigma 0 repeats the EnvSim plan exactly: no regret, the same pick at every step, clean frames.
    assert task["noisy0_decision_regret"] == [0.0, 0.0, 0.0] and task["noisy0_frame_mae"] == [0.0, 0.0, 0.0]
    assert np.all(np.asarray(task["_raw"]["noisy0_same_pick"]) == 1.0)
    assert pooled["noisy0_regret_over_spread"] == [0.0, 0.0, 0.0]
    assert pooled["ci95"]["noisy0_regret_over_spread"] == [[0.0, 0.0]] * 3
    # Sigma 60 perturbs every frame the follow-up policy reads (the first action is shared).
    assert all(40.0 < e < 60.0 for e in task["noisy60_frame_mae"])
    assert task["noisy60_decision_regret"][0] == 0.0
    # A blur changes the frame too, by less than heavy noise.
    assert all(0.0 < e < 40.0 for e in task["blurred1.5_frame_mae"])
    assert set(pooled["ci95"]) == {f"{p}{f}" for p in ("", "noisy0_", "noisy60_", "blurred1.5_")
                                   for f in ("regret_over_spread", "same_pick_clear")}
    text = (tmp_path / "results.md").read_text()
    assert "sim, noise 60/255: frame MAE" in text and "sim, noise 0/255: same pick (clear)" in text
    assert "sim, blur 1.5 px: dec. regret / spread" in text
    assert (tmp_path / "noise_ceiling.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_gained_simulator_controls_scale_the_follow_ups(copy_model_path):
    with torch.inference_mode(False):
        report = gap.main(["--world-model", str(copy_model_path), *SMALL_RUN, "--gained-sim", "1", "2"])
    task = report["tasks"]["PutCarrotOnPlate"]
    # Gain 1 is the EnvSim plan itself: no regret, the same pick, frames untouched.
    assert task["gained1_candidate_regret"] == [0.0, 0.0, 0.0] and task["gained1_frame_mae"] == [0.0, 0.0, 0.0]
    assert np.all(np.asarray(task["_raw"]["gained1_same_pick"]) == 1.0)
    # Gain 2 shares the first action (step 1 scores alike), then moves the arm elsewhere.
    assert task["gained2_candidate_regret"][0] == 0.0 and task["gained2_candidate_regret"][1:] != [0.0, 0.0]
    # The first action is shared, so both plans' translations agree there.
    assert task["envsim_translation_mm"][0] == pytest.approx(task["imagined_translation_mm"][0])
    # The copying model never moves the imagined arm, while its replayed plan does move the real one.
    assert task["imagined_ee_travel_cm"] == [0.0, 0.0, 0.0]
    assert all(t > 0.0 for t in task["replayed_ee_travel_cm"]) and all(t > 0.0 for t in task["envsim_ee_travel_cm"])


def test_gained_follow_ups_scale_only_the_translation():
    action = np.array([0.01, -0.02, 0.005, 0.1, 0.2, 0.3, 1.0], np.float32)
    before = action.copy()
    scaled = gap.gained_follow_ups(1.5)(action)
    assert np.allclose(scaled[:3], 1.5 * action[:3]) and np.array_equal(scaled[3:], action[3:])
    assert np.array_equal(action, before)  # the input is not changed


def test_the_noisy_follow_up_policy_reads_the_noisy_frames():
    import gymnasium as gym

    import sitcom_gym
    from sitcom_gym.policies import load_policy

    env = gym.make(sitcom_gym.widowx_id("PutCarrotOnPlate"), image_size=64)
    env.reset(seed=90_000)
    start, policy = env.unwrapped.get_sim_state(), load_policy("sft", seed=0)
    first = np.zeros((2, 7), np.float32)
    clean = gap.sim_plans(env, start, first, policy, 4, follow=True)
    noisy = gap.sim_plans(env, start, first, policy, 4, follow=True,
                          perceive=gap.noisy_frames(60.0, np.random.default_rng(0)))
    assert np.array_equal(clean["actions"][:, 0], noisy["actions"][:, 0])
    assert not np.allclose(clean["actions"][:, 1:], noisy["actions"][:, 1:])
    assert "perceived_mae" not in clean and noisy["perceived_mae"].shape == (4,)
    env.close()


def test_bootstrap_intervals_bracket_the_pooled_figures():
    rng = np.random.default_rng(1)
    spread = rng.uniform(0.0, 1.0, (40, 2))
    spread[:, 0] = 0.0  # no clear decision at step 1
    raw = {"spread": spread, "decision_regret": rng.uniform(0.0, 0.5, (40, 2)),
           "same_pick": rng.integers(0, 2, (40, 2)).astype(float)}
    ci = gap.bootstrap_intervals(raw, clear_spread=0.05, plan_sets=[""])
    ratio = raw["decision_regret"][:, 1].mean() / spread[:, 1].mean()
    low, high = ci["regret_over_spread"][1]
    assert low < ratio < high
    clear = spread[:, 1] > 0.05
    low, high = ci["same_pick_clear"][1]
    assert low < raw["same_pick"][clear, 1].mean() < high
    assert np.isnan(ci["same_pick_clear"][0]).all()
    # Identical decisions leave nothing to resample: the interval collapses onto the figure.
    flat = {k: np.ones((10, 2)) for k in ("spread", "decision_regret", "same_pick")}
    assert gap.bootstrap_intervals(flat, 0.05, [""])["regret_over_spread"] == [[1.0, 1.0], [1.0, 1.0]]


def test_bootstrap_resamples_whole_start_episodes():
    # 4 episodes of one task, each with 10 identical decisions: only 4 independent figures.
    picks = np.repeat([1.0, 0.0, 1.0, 1.0], 10)[:, None]
    raw = {"spread": np.ones((40, 1)), "decision_regret": np.repeat([0.1, 0.6, 0.2, 0.3], 10)[:, None],
           "same_pick": picks}
    independent = gap.bootstrap_intervals(raw, 0.05, [""])
    clustered = gap.bootstrap_intervals({**raw, "task": np.zeros(40), "episode": np.repeat(np.arange(4), 10)},
                                        0.05, [""])
    for name in ("regret_over_spread", "same_pick_clear"):
        (low_i, high_i), (low_c, high_c) = independent[name][0], clustered[name][0]
        assert high_c - low_c > 1.5 * (high_i - low_i), name
    # drawn within tasks: a task whose episodes agree keeps its figure in every resample
    two_tasks = {"spread": np.ones((8, 1)), "decision_regret": np.array([[0.0]] * 4 + [[1.0]] * 4),
                 "same_pick": np.ones((8, 1)), "task": np.repeat([0, 1], 4), "episode": np.tile([0, 0, 1, 1], 2)}
    assert gap.bootstrap_intervals(two_tasks, 0.05, [""])["regret_over_spread"][0] == [0.5, 0.5]
    # ... and within start temperatures: the greedy half and the T=1 half keep their shares
    halves = {**two_tasks, "task": np.zeros(8), "start_temperature": np.repeat([0.0, 1.0], 4),
              "episode": np.repeat(np.arange(4), 2)}
    assert gap.bootstrap_intervals(halves, 0.05, [""])["regret_over_spread"][0] == [0.5, 0.5]
    assert [len(episodes) for episodes in gap.episode_strata(halves).values()] == [2, 2]


def test_start_episodes_share_the_states_greedy_first():
    assert gap.start_episodes(2, 5) == [(0.0, 2), (1.0, 3)]  # as the two-episode default always did
    assert gap.start_episodes(4, 18) == [(0.0, 4), (0.0, 4), (1.0, 5), (1.0, 5)]
    assert gap.start_episodes(1, 3) == [(0.0, 3)]
    assert gap.start_episodes(2, 1) == [(0.0, 0), (1.0, 1)]  # one state: from the T=1 episode, as before


def test_control_labels():
    assert gap.control_label("gained1.5_") == "gain 1.5x"
    assert gap.control_label("noisy4_") == "noise 4/255" and gap.control_label("blurred0.5_") == "blur 0.5 px"
    assert gap.control_kind("blurred0.5_") == ("blurred", "0.5")
    with pytest.raises(ValueError, match="'rotated2_' is not a control's prefix"):
        gap.control_label("rotated2_")


def test_blurred_frames_smooth_an_edge():
    image = np.zeros((8, 8, 3), np.uint8)
    image[:, 4:] = 200
    blurred = gap.blurred_frames(1.0)({"image": image})["image"]
    assert blurred.dtype == np.uint8 and blurred.shape == image.shape
    assert 0 < blurred[0, 3, 0] < 100 < blurred[0, 4, 0] < 200  # the edge is softened on both sides
    assert blurred[0, 0, 0] == 0 and blurred[0, 7, 0] == 200


def test_noisy_frames_keep_the_image_type():
    image = np.full((4, 4, 3), 250, np.uint8)
    noisy = gap.noisy_frames(20.0, np.random.default_rng(0))({"image": image, "state": np.zeros(7)})["image"]
    assert noisy.dtype == np.uint8 and noisy.shape == image.shape
    assert noisy.max() == 255 and not np.array_equal(noisy, image)


def test_gap_refuses_seeds_outside_validation():
    with pytest.raises(ValueError, match="validation range"):
        gap.main(["--first-seed", "100000"])
    with pytest.raises(ValueError, match="validation range"):
        gap.main(["--first-seed", "89000"])
    with pytest.raises(ValueError, match="--noisy-sim -1"):
        gap.main(["--noisy-sim", "-1"])
    with pytest.raises(ValueError, match="--noisy-sim 4 is given twice"):
        gap.main(["--noisy-sim", "4", "2", "4.0"])
    with pytest.raises(ValueError, match="--blurred-sim 0 is not a blur sigma"):
        gap.main(["--blurred-sim", "0"])
    with pytest.raises(ValueError, match="--gained-sim 0 is not a translation gain"):
        gap.main(["--gained-sim", "0"])


def test_gap_refuses_start_episodes_outside_1_to_50():
    for bad in ("0", "51"):
        with pytest.raises(ValueError, match=f"--start-episodes {bad} must be 1-50"):
            gap.main(["--start-episodes", bad])
