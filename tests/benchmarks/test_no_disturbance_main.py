"""benchmarks/no_disturbance.py run as a script: a few trials and their summary.

The trials themselves, every planner kind and the leaks they catch, are tested in
tests/reliability/test_no_disturbance.py.
"""

import re

import pytest

from benchmarks import no_disturbance


def test_a_few_trials_print_their_summary_by_kind(capsys):
    assert no_disturbance.main(["--trials", "3", "--seed", "1", "--kinds", "envsim,gym_envsim"]) == 0
    lines = capsys.readouterr().out.splitlines()
    summary = [line for line in lines if line.startswith("no-disturbance trials: ")]
    assert len(summary) == 1
    assert re.fullmatch(r"no-disturbance trials: 3 run, 0 differ \(\d+s; seed 1; kinds envsim, gym_envsim\)",
                        summary[0])
    by_kind = {m.group(1): int(m.group(2)) for line in lines
               if (m := re.fullmatch(r" +(\w+) +(\d+) trials, 0 differ", line))}
    assert set(by_kind) <= {"envsim", "gym_envsim"} and sum(by_kind.values()) == 3


def test_an_unknown_planner_kind_is_named(capsys):
    with pytest.raises(SystemExit):
        no_disturbance.main(["--trials", "1", "--kinds", "envsim,mcts"])
    assert "unknown planner kinds ['mcts']" in capsys.readouterr().err
