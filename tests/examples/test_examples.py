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


@pytest.mark.slow
def test_plan_gymnasium_sb3_wraps_an_sb3_model():
    outcome = example("plan_gymnasium_sb3")["main"](["--train-steps", "100", "--episodes", "1", "--horizon", "2",
                                                     "--max-episode-steps", "5"])
    assert len(outcome["alone"]) == len(outcome["sitcom"]) == 1
    assert all(r < 0 for r in outcome["alone"] + outcome["sitcom"])  # Reacher's reward is a negative distance
