"""experiments/reward_agreement.py: the scorers it builds, two rankers side by side included."""

import pytest

from experiments import reward_agreement as bench
from sitcom_gym.catalog import CHECKPOINT_DIR, SHIPPED_REWARD_RANKER


def test_a_second_ranker_is_a_scorer_of_its_own():
    from sitcom_gym.planning.reward_ranker import RankerReward

    path = CHECKPOINT_DIR / SHIPPED_REWARD_RANKER
    scorers = bench.build_scorers(["learned", f"learned:{path}"], None, None)
    assert list(scorers) == ["learned", f"learned:{path}"]
    assert all(isinstance(s, RankerReward) for s in scorers.values())
    with pytest.raises(SystemExit, match="Unknown scorer.*'learnt'.*learned:PATH"):
        bench.build_scorers(["learnt"], None, None)


def test_saved_decisions_print_the_same_table_again(tmp_path, capsys):
    import numpy as np

    rng = np.random.default_rng(0)
    records = {task: {kind: [(rng.random(5), {"learned": rng.random(5), "learned:a/b.pt": rng.random(5)})
                             for _ in range(6)] for kind in ("rendered", "imagined")}
               for task in ("put_carrot_on_plate", "put_spoon_on_towel")}
    first = bench.agreement_table(records, 0.05)
    bench.save_records(tmp_path / "scores.npz", records)
    capsys.readouterr()
    again = bench.main(["--from-saved", str(tmp_path / "scores.npz")])
    assert again == first and "learned:a/b.pt" in capsys.readouterr().out
    np.savez(tmp_path / "empty.npz", nothing=np.zeros(1))
    with pytest.raises(ValueError, match="holds no decisions"):
        bench.main(["--from-saved", str(tmp_path / "empty.npz")])


def test_saved_decisions_are_scored_again_as_a_reward_sees_them(tmp_path, capsys):
    import numpy as np

    from sitcom_gym.planning.base import Rollouts
    from sitcom_gym.planning.perceived import PerceivedReward

    rng = np.random.default_rng(1)

    def decision():
        n, horizon = 5, 3
        obs = {"image": rng.integers(0, 255, (64, 64, 3), np.uint8), "state": rng.random(7).astype(np.float32),
               "instruction": "put carrot on plate"}
        states = rng.random((n, horizon + 1, 7)).astype(np.float32)
        states[:, 0] = obs["state"]
        rollouts = Rollouts(initial_obs=obs, actions=rng.random((n, horizon, 7)).astype(np.float32), states=states,
                            final_obs={"image": rng.integers(0, 255, (n, 64, 64, 3), np.uint8), "state": states[:, -1]},
                            real_env=object(), final_infos=[{}] * n)
        truth = {"ee_pos": rng.random((n, 3)), "source_pos": rng.random((n, 3)), "target_pos": rng.random((n, 3)),
                 "is_grasped": rng.random(n) > 0.5, "is_success": np.zeros(n, bool)}
        return rng.random(n), bench.robot_view(rollouts), truth

    decisions = {"put_carrot_on_plate": {kind: [decision() for _ in range(3)] for kind in ("rendered", "imagined")}}
    bench.save_decisions(tmp_path / "decisions.npz", decisions)
    loaded = bench.load_decisions(tmp_path / "decisions.npz")
    for kind, rows in decisions["put_carrot_on_plate"].items():
        for (oracle, view, truth), (oracle2, view2, truth2) in zip(rows, loaded["put_carrot_on_plate"][kind]):
            assert view.real_env is None and view.final_infos is None  # what a reward may read, nothing else
            np.testing.assert_array_equal(oracle, oracle2)
            for a, b in ((view.states, view2.states), (view.actions, view2.actions),
                         (view.final_obs["image"], view2.final_obs["image"]),
                         (view.final_obs["state"], view2.final_obs["state"]),
                         (view.initial_obs["image"], view2.initial_obs["image"]),
                         (view.initial_obs["state"], view2.initial_obs["state"]),
                         *((truth[f], truth2[f]) for f in bench.TRUTH_FIELDS)):
                np.testing.assert_array_equal(a, b)
            assert view2.final_obs["instruction"] == ["put carrot on plate"] * 5
    capsys.readouterr()
    results = bench.main(["--from-decisions", str(tmp_path / "decisions.npz"), "--scorers", "perceived"])
    expected = bench.agreement_table({"put_carrot_on_plate": {kind: [
        (oracle, {"perceived": PerceivedReward().score(view)}) for oracle, view, _ in rows]
        for kind, rows in decisions["put_carrot_on_plate"].items()}}, 0.05)
    assert results == expected  # the loaded decisions score as the originals do
    bench.save_records(tmp_path / "scores.npz", {"put_carrot_on_plate": {"rendered": [
        (np.zeros(5), {"perceived": np.zeros(5)})]}})  # a --save file, not a --save-decisions one
    with pytest.raises(ValueError, match=r"not a --save-decisions file.*lacks \['instruction', 'initial_image'"):
        bench.load_decisions(tmp_path / "scores.npz")


def test_candidate_files_are_scored_as_decisions_of_both_frame_kinds(tmp_path):
    import numpy as np

    from sitcom_gym.envs import WidowXEnv
    from sitcom_gym.planning.perceived import PerceivedReward

    env = WidowXEnv("put_carrot_on_plate", image_size=64)
    obs, _ = env.reset(seed=90_456)
    env.close()
    n, rng = 3, np.random.default_rng(1)
    sets = {"seeds": np.array([90, 91]), "instructions": np.array([obs["instruction"]] * 2),
            "initial_images": np.stack([obs["image"]] * 2), "initial_states": np.stack([obs["state"]] * 2)}
    for prefix in ("", "wm_"):
        states = np.repeat(obs["state"][None, None, None], 2, 0).repeat(n, 1).repeat(4, 2)
        states[:, :, -1, :3] += rng.normal(0, 0.05, (2, n, 3))
        sets.update({f"{prefix}frames": np.repeat(obs["image"][None, None], 2, 0).repeat(n, 1),
                     f"{prefix}actions": np.full((2, n, 3, 7), -1.0 if prefix else 1.0, np.float32),
                     f"{prefix}state_trajectories": states,
                     f"{prefix}rewards": rng.normal(0, 1, (2, n)).astype(np.float32)})
    sets["final_states"], sets["wm_states"] = sets["state_trajectories"][:, :, -1], sets["wm_state_trajectories"][:, :, -1]
    np.savez(tmp_path / "sets.npz", **sets)
    results = bench.main(["--from-candidates", str(tmp_path / "sets.npz"), "--scorers", "perceived"])
    assert results[("rendered", "all", "perceived")]["decisions"] == 2
    assert results[("imagined", "all", "perceived")]["decisions"] == 2
    decisions = bench.load_candidate_sets([str(tmp_path / "sets.npz")])
    oracle, rollouts, _ = decisions["put_carrot_on_plate"]["imagined"][1]
    np.testing.assert_array_equal(oracle, sets["wm_rewards"][1])  # the imagined plans' oracle scores
    np.testing.assert_array_equal(rollouts.final_obs["state"], sets["wm_states"][1])
    np.testing.assert_array_equal(rollouts.actions, sets["wm_actions"][1])
    np.testing.assert_array_equal(rollouts.states, sets["wm_state_trajectories"][1])
    assert rollouts.real_env is None and rollouts.final_infos is None  # as a reward sees them
    assert np.all(np.isfinite(PerceivedReward().score(rollouts)))
    oracle, rollouts, _ = decisions["put_carrot_on_plate"]["rendered"][0]
    np.testing.assert_array_equal(oracle, sets["rewards"][0])
    np.testing.assert_array_equal(rollouts.actions, sets["actions"][0])
    with pytest.raises(FileNotFoundError, match="missing.npz does not exist"):
        bench.load_candidate_sets([str(tmp_path / "missing.npz")])
    np.savez(tmp_path / "rendered_only.npz", **{k: v for k, v in sets.items() if not k.startswith("wm_")})
    with pytest.raises(ValueError, match=r"rendered_only.npz lacks \['wm_frames'"):
        bench.load_candidate_sets([str(tmp_path / "rendered_only.npz")])
    with pytest.raises(SystemExit):
        bench.main(["--from-candidates", str(tmp_path / "sets.npz"), "--from-saved", str(tmp_path / "sets.npz")])


def test_fresh_decisions_are_scored_saved_and_printed_again(tiny_world_model, tmp_path, capsys):
    from tiny_vla import tiny_vla

    policy = tiny_vla(image_size=64).save(tmp_path / "vla.pt")
    decisions, scores = tmp_path / "decisions.npz", tmp_path / "scores.npz"
    results = bench.main(["--policy", str(policy), "--tasks", "put_carrot_on_plate", "--scorers", "perceived",
                          "--episodes", "1", "--decisions", "2", "--num-candidates", "2", "--horizon", "2",
                          "--world-model", str(tiny_world_model(64)), "--save", str(scores),
                          "--save-decisions", str(decisions)])
    assert {key[:2] for key in results} == {(kind, task) for kind in ("rendered", "imagined")
                                             for task in ("put_carrot_on_plate", "all")}
    assert results[("rendered", "all", "perceived")]["decisions"] == 2
    assert results[("imagined", "all", "perceived")]["decisions"] == 2
    printed = capsys.readouterr().out
    assert "  put_carrot_on_plate: 1 episodes, 2 decisions, clear rendered " in printed
    assert "| perceived | " in printed and "| (world-model imagination of the same decisions) | " in printed
    saved = bench.load_decisions(decisions)["put_carrot_on_plate"]
    assert sorted(saved) == ["imagined", "rendered"] and all(len(rows) == 2 for rows in saved.values())
    for oracle, rollouts, truth in saved["imagined"]:
        assert oracle.shape == (2,) and rollouts.actions.shape == (2, 2, 7) and set(truth) == set(bench.TRUTH_FIELDS)
    assert bench.main(["--from-saved", str(scores)]) == results  # the saved scores give the same table
