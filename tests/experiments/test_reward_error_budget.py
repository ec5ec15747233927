"""experiments/reward_error_budget.py: the formula on the true state agrees with an oracle of that formula."""

import numpy as np
import pytest

from experiments import reward_agreement as agreement
from experiments import reward_error_budget as bench


def test_all_true_quantities_recover_an_oracle_of_the_same_formula(tmp_path):
    from sitcom_gym.envs import WidowXEnv
    from sitcom_gym.planning.base import Rollouts
    from sitcom_gym.planning.perceived import ObjectLocator, TaskState, task_spec, task_terms

    env = WidowXEnv("put_carrot_on_plate", image_size=64)
    obs, info = env.reset(seed=90_321)
    env.close()
    spec, rng, n = task_spec(obs["instruction"]), np.random.default_rng(0), 5
    rows = []
    for _ in range(8):
        truth = {"ee_pos": info["source_pos"] + rng.normal(0, 0.05, (n, 3)),
                 "source_pos": info["source_pos"] + rng.normal(0, 0.02, (n, 3)),
                 "target_pos": np.repeat(info["target_pos"][None], n, 0),
                 "is_grasped": rng.random(n) < 0.4, "is_success": rng.random(n) < 0.2}
        state = TaskState(ee=truth["ee_pos"], source=truth["source_pos"], target=truth["target_pos"],
                          grasped=truth["is_grasped"], held=np.zeros(n, bool), on_target=truth["is_success"])
        oracle = np.sum(list(task_terms(spec, state).values()), axis=0)  # gripper open: never "held"
        states = np.repeat(obs["state"][None, None], n, 0).repeat(4, 1)
        states[:, -1, :3] = truth["ee_pos"] + rng.normal(0, 0.02, (n, 3))  # the perceived end effector is off
        rollouts = Rollouts(initial_obs=obs, actions=np.ones((n, 3, 7), np.float32), states=states,
                            final_obs={"image": np.repeat(obs["image"][None], n, 0), "state": states[:, -1]})
        rows.append((oracle, rollouts, truth))
    results = bench.budget({"put_carrot_on_plate": {"rendered": rows}}, ObjectLocator.from_policy("sft"),
                           "rendered", {}, 0.05)
    assert results["all true"]["clear"] == 8 and results["all true"]["clear_agreement"] == 1.0
    assert results["all true"]["gap_closed"] == 1.0
    assert results["perceived"]["gap_closed"] < 1.0  # the perceived end effector and grasps are not the truth
    with pytest.raises(ValueError, match="needs a ranker"):
        bench.budget({"put_carrot_on_plate": {"rendered": rows}}, ObjectLocator.from_policy("sft"), "rendered",
                     bench.PERCEPTIONS["pooled, the ranker's grasp head"], 0.05)

    # the script, on a saved decisions file: every perception, and the perception-error table
    agreement.save_decisions(tmp_path / "decisions.npz", {"put_carrot_on_plate": {"rendered": rows}})
    printed = bench.main([str(tmp_path / "decisions.npz")])
    for perception in bench.PERCEPTIONS:
        assert printed[("rendered", perception, "all true")]["clear_agreement"] == 1.0
        errors = printed[("rendered", perception, "errors")]
        assert 0 <= errors["grasp_accuracy"] < 1  # no grasp is closed on: the true grasps are missed
        assert errors["source_error_cm"] > 0
