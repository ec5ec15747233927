"""Every script in examples/ runs on a tiny budget, so the README's examples cannot rot."""

import runpy
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def example(name: str):
    """The namespace of ``examples/<name>.py``, loaded as a module (its ``__main__`` block does not run)."""
    return runpy.run_path(str(EXAMPLES / f"{name}.py"), run_name=f"examples.{name}")


def test_every_example_is_tested():
    tested = {"plan_widowx", "plan_dm_control", "plan_gymnasium_sb3", "world_model_cem", "train_world_model"}
    assert {p.stem for p in EXAMPLES.glob("*.py")} == tested


def test_plan_widowx_runs_planned_decisions():
    outcome = example("plan_widowx")["main"](["--num-candidates", "2", "--horizon", "3", "--max-decisions", "2"])
    assert outcome["decisions"] == 2
    assert outcome["real_steps"] == 6  # execute="plan": each decision runs its whole 3-step plan
    assert isinstance(outcome["success"], bool)


def test_plan_dm_control_planning_beats_the_null_policy():
    outcome = example("plan_dm_control")["main"](["--steps", "150"])
    # The null policy never swings the pole up (return ~0); planning over noisy candidates does.
    assert outcome["alone"] < 0.01
    assert outcome["sitcom"] > 5.0


def test_plan_gymnasium_sb3_wraps_an_sb3_model():
    outcome = example("plan_gymnasium_sb3")["main"](["--train-steps", "100", "--episodes", "1", "--horizon", "2",
                                                     "--max-episode-steps", "5"])
    assert len(outcome["alone"]) == len(outcome["sitcom"]) == 1
    assert all(r < 0 for r in outcome["alone"] + outcome["sitcom"])  # Reacher's reward is a negative distance


def test_world_model_cem_plans_in_imagination_and_moves_the_real_arm():
    outcome = example("world_model_cem")["main"](["--steps", "4", "--horizon", "3", "--candidates", "8",
                                                  "--optim-steps", "2", "--lift", "0.05"])
    start, end = outcome["heights"][0], outcome["heights"][-1]
    # The imagined reward asks for a gripper 5 cm higher: the real arm rises (a null or random plan stays put).
    assert end - start > 0.02


def test_train_world_model_records_trains_and_loads(tmp_path):
    outcome = example("train_world_model")["main"](["--out", str(tmp_path), "--episodes", "2", "--steps", "3",
                                                    "--channels", "8"])
    from sitcom_gym.data.episodes import list_episodes

    assert len(list_episodes(tmp_path / "episodes")) == 2
    assert (tmp_path / "run" / "model.pt").is_file()
    assert outcome["summary"]["steps"] == 3
    td = outcome["world"].reset_from_observation(
        {"image": __import__("numpy").zeros((64, 64, 3), "uint8"), "state": __import__("numpy").zeros(7, "float32"),
         "instruction": "put carrot on plate"}, 2)
    assert td["pixels"].shape == (2, 64, 64, 3)
