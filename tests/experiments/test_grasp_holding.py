"""experiments/grasp_holding.py: its summary on hand-made results, its checks, and one real short episode."""

import numpy as np
import pytest

from experiments import grasp_holding as holding


def test_summary_of_hand_made_results():
    results = [{"success": True, "grasp": {"ever_grasped": True, "steps_held": 20, "releases": 1, "gripper_flips": 2}},
               {"success": False, "grasp": {"ever_grasped": True, "steps_held": 4, "releases": 2, "gripper_flips": 5}},
               {"success": False, "grasp": {"ever_grasped": False, "steps_held": 0, "releases": 0, "gripper_flips": 1}}]
    row = holding.summarise(results)
    assert row["episodes"] == 3 and row["success"] == pytest.approx(1 / 3)
    assert row["ever_grasped"] == pytest.approx(2 / 3)
    assert row["steps_held_when_grasped"] == 12.0  # the episode that never grasped is left out
    assert row["releases"] == 1.0 and row["gripper_flips"] == pytest.approx(8 / 3)
    assert np.isnan(holding.summarise(results[2:])["steps_held_when_grasped"])


@pytest.mark.parametrize("argv, message", [(["--first-seed", "100000"], "--first-seed 100000"),
                                           (["--execute", "5,0"], "--execute '0'"),
                                           (["--methods", "sft"], "--methods 'sft' does not plan")])
def test_bad_arguments_are_named(argv, message):
    with pytest.raises(ValueError, match=message):
        holding.main(argv)


def test_one_short_world_model_episode(monkeypatch):
    from sitcom_gym.eval import runner

    ran, run_episode = [], runner.run_episode
    monkeypatch.setattr(runner, "run_episode", lambda spec: ran.append((spec, run_episode(spec))) or ran[-1][1])
    rows = holding.main(["--methods", "sitcom-wm", "--execute", "5", "--tasks", "PutCarrotOnPlate", "--episodes", "1",
                         "--num-candidates", "2", "--horizon", "2"])
    ((spec, (result, _)),) = ran  # one episode, of the asked method, k, task, budget and first validation seed
    assert (spec.method, spec.execute, spec.task, spec.seed, spec.num_candidates, spec.horizon, spec.policy) == (
        "sitcom-wm", "5", "PutCarrotOnPlate", holding.RECEDING_HORIZON_SEED, 2, 2, "sft")
    # the row is that episode's result, summarised
    assert list(rows) == [("sitcom-wm", "5")]
    assert rows[("sitcom-wm", "5")] == pytest.approx(holding.summarise([result]), nan_ok=True)
    assert rows[("sitcom-wm", "5")]["gripper_flips"] == result["grasp"]["gripper_flips"]
