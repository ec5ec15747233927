"""Candidate collection and the ranker trainer: smoke runs, resume, bad inputs."""

import numpy as np
import pytest

COLLECT = ["--tasks", "put_carrot_on_plate", "--episodes-per-task", "4", "--first-seed", "100", "--num-candidates",
           "3", "--horizon", "3", "--max-decisions", "2", "--explore", "0.5"]


@pytest.fixture(scope="module")
def candidates(tmp_path_factory):
    from sitcom_gym.trainers import reward_candidates

    out = tmp_path_factory.mktemp("candidates") / "sets.npz"
    reward_candidates.main(COLLECT + ["--out", str(out)])
    return out


def test_candidate_sets_hold_what_the_simulator_gives(candidates):
    from sitcom_gym.envs import WidowXEnv

    d = np.load(candidates)
    assert d["frames"].shape == d["wm_frames"].shape == (8, 3, 64, 64, 3)
    assert d["actions"].shape == d["wm_actions"].shape == (8, 3, 3, 7)
    assert d["state_trajectories"].shape == d["wm_state_trajectories"].shape == (8, 3, 4, 7)
    np.testing.assert_array_equal(d["state_trajectories"][:, :, -1], d["final_states"])
    np.testing.assert_array_equal(d["wm_state_trajectories"][:, :, -1], d["wm_states"])
    assert d["seeds"].tolist() == [100, 100, 101, 101, 102, 102, 103, 103]
    env = WidowXEnv("put_carrot_on_plate", image_size=64)
    for prefix, states in (("", "final_states"), ("wm_", "wm_states")):
        obs, _ = env.reset(seed=100)
        np.testing.assert_array_equal(obs["image"], d["initial_images"][0])
        for a in d[f"{prefix}actions"][0, 1]:  # replaying the second candidate of the first decision
            obs, reward, *_ = env.step(a)
        assert reward == pytest.approx(float(d[f"{prefix}rewards"][0, 1]), abs=1e-5)  # the oracle's score
        if not prefix:
            np.testing.assert_array_equal(obs["image"], d["frames"][0, 1])
            np.testing.assert_allclose(obs["state"], d[states][0, 1], atol=1e-6)
    env.close()


def test_collection_resumes_and_refuses_other_settings(candidates, tmp_path):
    import shutil

    from sitcom_gym.trainers import reward_candidates

    parts = tmp_path / "sets.npz.parts"
    shutil.copytree(str(candidates) + ".parts", parts)
    (parts / "put_carrot_on_plate_102.npz").unlink()  # as if killed during that episode
    reward_candidates.main(COLLECT + ["--out", str(tmp_path / "sets.npz")])
    before, after = np.load(candidates), np.load(tmp_path / "sets.npz")
    for key in before:
        np.testing.assert_array_equal(before[key], after[key], err_msg=key)
    with pytest.raises(ValueError, match="other settings"):
        reward_candidates.main(COLLECT[:-1] + ["0.0", "--out", str(tmp_path / "sets.npz")])
    with pytest.raises(ValueError, match="evaluation seeds"):
        reward_candidates.main(["--first-seed", "99999", "--episodes-per-task", "2", "--out", str(tmp_path / "x.npz")])


def _train(candidates, run_dir, steps, extra=()):
    from sitcom_gym.trainers import reward_ranker

    return reward_ranker.main(["--data-files", str(candidates), "--out-dir", str(run_dir), "--val-every-nth-seed", "2",
                               "--sets-per-batch", "4", "--hidden", "8", "--eval-every", "2", "--checkpoint-every",
                               "2", "--steps", str(steps), *extra])


def test_ranker_trains_resumes_bit_identical_and_scores(candidates, tmp_path, monkeypatch, capsys):
    import time

    import torch

    from sitcom_gym.trainers import reward_ranker

    from sitcom_gym.planning.perceived import perceive, perception_features
    from sitcom_gym.planning.reward_ranker import RankerReward
    from sitcom_gym.trainers.common import load_checkpoint
    from sitcom_gym.trainers.reward_ranker import decision_rollouts

    grasp = ["--grasp-weight", "1", "--clear-gap", "0"]  # every decision with a spread is clear
    metrics = _train(candidates, tmp_path / "a", 4, ["--export-path", str(tmp_path / "a.pt"), *grasp])
    save = reward_ranker.save_checkpoint

    def save_then_die(path, state):  # the run is killed right after its step-2 checkpoint
        save(path, state)
        if state.get("step") == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(reward_ranker, "save_checkpoint", save_then_die)
    started = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        _train(candidates, tmp_path / "b", 4, grasp)
    killed_seconds = load_checkpoint(tmp_path / "b" / "checkpoint.pt")["train_seconds"]
    monkeypatch.setattr(reward_ranker, "save_checkpoint", save)
    _train(candidates, tmp_path / "b", 4, ["--export-path", str(tmp_path / "b.pt"), *grasp])
    wall_seconds = time.perf_counter() - started
    assert "at step 2" in capsys.readouterr().err
    a, b = load_checkpoint(tmp_path / "a.pt"), load_checkpoint(tmp_path / "b.pt")
    assert a["model"].keys() == b["model"].keys()
    for key in a["model"]:
        assert torch.equal(a["model"][key], b["model"][key]), key
    run = load_checkpoint(tmp_path / "b" / "checkpoint.pt")
    # the resumed run adds its own steps' time to the killed run's; both runs fit in the wall clock
    assert run["step"] == 4 and 0 < killed_seconds < run["train_seconds"] <= wall_seconds
    assert run["data"]["files"][0]["used"] == 8 and len(run["data"]["files"][0]["sha256"]) == 64
    assert a["steps"] == 4 and a["data"]["train_decisions"] == 4 and a["data"]["val_decisions"] == 4

    reward = RankerReward(tmp_path / "a.pt", scoring="mlp")
    rollouts = decision_rollouts(dict(np.load(candidates)), 0, "imagined")
    scores = reward.score(rollouts)
    assert scores.shape == (3,) and np.all(np.isfinite(scores))
    p = perceive(rollouts, reward.locator)
    with torch.no_grad():
        out = reward.model.outputs(torch.from_numpy(perception_features(p))[None])[0]
        expected = reward.model(torch.from_numpy(perception_features(p))[None])[0]
    np.testing.assert_allclose(scores, expected.numpy(), rtol=1e-6)

    # scoring="formula" (reward="learned"): the task reward's formula on the perceived state, with
    # the grasp head telling which candidates hold the source
    from sitcom_gym.planning.perceived import perceived_state, task_terms

    def formula_of(grasped):
        return np.sum(list(task_terms(p.spec, perceived_state(p, pooled=True, grasped=grasped)).values()), 0)

    formula = RankerReward(tmp_path / "a.pt")
    np.testing.assert_allclose(formula.score(rollouts), formula_of((out[:, 1] > 0).numpy()), rtol=1e-9)
    # the trainer's val_*_formula_* figures are this scoring's agreement on its validation decisions
    from sitcom_gym.planning.reward_ranker import agreement_metrics

    data = dict(np.load(candidates))
    val = np.flatnonzero(data["seeds"] % 2 == 1)
    for source, rewards in (("rendered", data["rewards"]), ("imagined", data["wm_rewards"])):
        m = agreement_metrics(rewards[val].astype(np.float32),
                              [formula.score(decision_rollouts(data, i, source)) for i in val], 0.0)
        assert m["clear"] > 0 and metrics[f"val_{source}_clear"] == m["clear"]
        for key in ("clear_agreement", "gap_closed", "spearman"):
            assert metrics[f"val_{source}_formula_{key}"] == pytest.approx(m[key]), (source, key)
        # and the val_SOURCE_* figures are the MLP's own score's agreement (scoring="mlp")
        m = agreement_metrics(rewards[val].astype(np.float32),
                              [reward.score(decision_rollouts(data, i, source)) for i in val], 0.0)
        for key in ("clear_agreement", "gap_closed", "spearman"):
            assert metrics[f"val_{source}_{key}"] == pytest.approx(m[key]), (source, key)
    with torch.no_grad():  # a head sure that every candidate holds the source
        formula.model.mlp[-1].weight[1].zero_()
        formula.model.mlp[-1].bias[1] = 50.0
    np.testing.assert_allclose(formula.score(rollouts), formula_of(np.ones(3, bool)), rtol=1e-9)
    assert not np.allclose(formula_of(np.ones(3, bool)), formula_of(np.zeros(3, bool)))


def test_ranker_rejects_bad_inputs(candidates, tmp_path):
    import dataclasses

    from sitcom_gym.planning.reward_ranker import RankerReward
    from sitcom_gym.trainers.common import load_checkpoint, make_config, save_checkpoint
    from sitcom_gym.trainers.reward_ranker import RankerTrainConfig, decision_rollouts

    _train(candidates, tmp_path / "run", 2, ["--export-path", str(tmp_path / "r.pt")])
    with pytest.raises(ValueError, match="other settings"):
        _train(candidates, tmp_path / "run", 4, ["--lr", "0.1"])
    with pytest.raises(ValueError, match="No decisions with seed"):
        _train(candidates, tmp_path / "low", 2, ["--max-seed", "50"])
    with pytest.raises(ValueError, match="below 90000"):
        make_config(RankerTrainConfig, {"max_seed": 95_000})
    with pytest.raises(ValueError, match="frames"):
        make_config(RankerTrainConfig, {"frames": ["depth"]})
    with pytest.raises(ValueError, match="Unknown config key.*residual"):  # an option that never shipped
        make_config(RankerTrainConfig, {"residual": "pooled_reward"})

    with pytest.raises(ValueError, match="has no grasp head"):
        RankerReward(tmp_path / "r.pt")  # trained without --grasp-weight: only its own score
    with pytest.raises(ValueError, match="scoring must be one of"):
        RankerReward(tmp_path / "r.pt", scoring="mean")
    reward = RankerReward(tmp_path / "r.pt", scoring="mlp")
    rollouts = decision_rollouts(dict(np.load(candidates)), 0, "rendered")
    other = dataclasses.replace(rollouts, initial_obs=dict(rollouts.initial_obs, instruction="put the cup on the mug"))
    with pytest.raises(ValueError, match="not 'put the cup on the mug'"):
        reward.score(other)
    small = dict(rollouts.final_obs, image=rollouts.final_obs["image"][:, ::2, ::2])
    with pytest.raises(ValueError, match=r"\(B, 64, 64, 3\) uint8 frames"):
        reward.score(dataclasses.replace(rollouts, final_obs=small))
    with pytest.raises(ValueError, match="final frames and proprio states"):
        reward.score(dataclasses.replace(rollouts, final_obs=None))

    save_checkpoint(tmp_path / "vla.pt", {"kind": "sitcom_vla"})
    with pytest.raises(ValueError, match="expected 'sitcom_reward_ranker'"):
        RankerReward(tmp_path / "vla.pt")
    state = load_checkpoint(tmp_path / "r.pt")
    state["config"]["features"] = state["config"]["features"][:-1]
    save_checkpoint(tmp_path / "old.pt", state)
    with pytest.raises(ValueError, match="other features"):
        RankerReward(tmp_path / "old.pt")
    state = load_checkpoint(tmp_path / "r.pt")
    state["config"]["image_size"] = 128
    save_checkpoint(tmp_path / "size.pt", state)
    with pytest.raises(ValueError, match="frame size 128"):
        RankerReward(tmp_path / "size.pt")
    with pytest.raises(FileNotFoundError, match="reward_ranker"):
        RankerReward(tmp_path / "missing.pt")


def test_old_field_names_read_from_yaml_with_a_warning_and_old_flags_name_the_new_ones(tmp_path, capsys):
    from sitcom_gym.trainers.common import make_config, parse_config
    from sitcom_gym.trainers.reward_candidates import CandidateConfig
    from sitcom_gym.trainers.reward_ranker import RankerTrainConfig

    old = tmp_path / "old.yaml"
    old.write_text("data: [a.npz, b.npz]\nrun_dir: runs/r\nthreads: 2\nsteps: 7\n")
    with pytest.warns(DeprecationWarning) as caught:
        cfg = parse_config(RankerTrainConfig, ["--config", str(old), "--num-threads", "3"])
    assert (cfg.data_files, cfg.out_dir, cfg.num_threads, cfg.steps) == (("a.npz", "b.npz"), "runs/r", 3, 7)
    messages = sorted(str(w.message) for w in caught)
    assert len(messages) == 3 and all(str(old) in m for m in messages)
    assert "RankerTrainConfig field 'data' was renamed 'data_files'" in messages[0]
    with pytest.warns(DeprecationWarning, match="'threads' was renamed 'num_threads'"):
        assert make_config(CandidateConfig, {"threads": 2}).num_threads == 2
    with pytest.raises(ValueError, match="'data' was renamed 'data_files', and both are given"):
        make_config(RankerTrainConfig, {"data": ["a.npz"], "data_files": ["b.npz"]})
    for cls, flag, new in ((RankerTrainConfig, "--run-dir", "--out-dir"), (RankerTrainConfig, "--data", "--data-files"),
                           (CandidateConfig, "--threads", "--num-threads")):
        with pytest.raises(SystemExit):
            parse_config(cls, [flag, "x"])
        assert f"{flag} was renamed {new}" in capsys.readouterr().err


def test_a_run_folder_recorded_with_the_old_field_names_resumes(candidates, tmp_path, capsys):
    import dataclasses

    from sitcom_gym.trainers.common import config_changes, load_checkpoint, make_config, save_checkpoint
    from sitcom_gym.trainers.reward_ranker import RankerTrainConfig

    _train(candidates, tmp_path / "run", 2)
    path = tmp_path / "run" / "checkpoint.pt"
    state = load_checkpoint(path)
    cfg = make_config(RankerTrainConfig, state["config"])
    config = state["config"]
    for old, new in RankerTrainConfig.RENAMED.items():
        config[old] = config.pop(new)
    save_checkpoint(path, state)  # as the trainer wrote it before the rename
    assert config_changes(config, cfg) == []
    assert config_changes(config, dataclasses.replace(cfg, num_threads=2, lr=0.1)) == ["lr", "num_threads"]
    _train(candidates, tmp_path / "run", 3)
    assert "resumed from" in capsys.readouterr().err and load_checkpoint(path)["step"] == 3


def test_candidate_files_with_state_trajectories(candidates, tmp_path):
    """The reward-agreement experiment reads every plan step's proprio state from the candidate files."""
    from sitcom_gym.trainers.reward_ranker import decision_rollouts, load_candidate_files

    data = dict(np.load(candidates))
    rollouts = decision_rollouts(data, 0, "imagined")
    np.testing.assert_array_equal(rollouts.states, data["wm_state_trajectories"][0])
    old = {k: v for k, v in data.items() if "trajectories" not in k}  # a file of the earlier collector
    np.savez(tmp_path / "old.npz", **old)
    with pytest.raises(ValueError, match=r"lacks \['state_trajectories', 'wm_state_trajectories'\]"):
        load_candidate_files([tmp_path / "old.npz"], 10**9, ("rendered", "imagined"), trajectories=True)
