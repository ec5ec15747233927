"""experiments/reward_planning.py: one short planned episode on a validation seed, and the seed check."""

import re

import pytest

from experiments import reward_planning
from tiny_vla import tiny_vla


def test_one_episode_prints_the_success_table(tmp_path, capsys):
    policy = tiny_vla(image_size=64).save(tmp_path / "vla.pt")
    success = reward_planning.main(["--methods", "sitcom-envsim", "--tasks", "PutCarrotOnPlate", "--episodes", "1",
                                    "--policy", str(policy), "--num-candidates", "2", "--horizon", "2"])
    assert list(success) == ["sitcom-envsim"] and list(success["sitcom-envsim"]) == ["PutCarrotOnPlate"]
    (outcome,) = success["sitcom-envsim"]["PutCarrotOnPlate"]
    printed = capsys.readouterr().out
    assert "Success on validation seeds 90000..90000, 1 episodes per task, n=2, l=2" in printed
    assert "| method | PutCarrotOnPlate | all | s per episode |" in printed
    share = f"{100 * float(outcome):.1f}%"
    assert re.search(rf"\| sitcom-envsim \| {re.escape(share)} \| {re.escape(share)} \| [\d.]+ \|", printed)


@pytest.mark.parametrize("first_seed", ["100000", "89999"])
def test_seeds_outside_validation_are_refused(first_seed):
    with pytest.raises(SystemExit, match="Use validation seeds"):
        reward_planning.main(["--first-seed", first_seed])
