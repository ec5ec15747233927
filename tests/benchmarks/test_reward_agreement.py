"""benchmarks/reward_agreement.py: the scorers it builds, two rankers side by side included."""

import pytest

from benchmark_loader import load_benchmark
from sitcom_gym.catalog import CHECKPOINT_DIR, SHIPPED_REWARD_RANKER


def test_a_second_ranker_is_a_scorer_of_its_own():
    from sitcom_gym.planning.reward_ranker import RankerReward

    bench = load_benchmark("reward_agreement")
    path = CHECKPOINT_DIR / SHIPPED_REWARD_RANKER
    scorers = bench.build_scorers(["learned", f"learned:{path}"], None, None)
    assert list(scorers) == ["learned", f"learned:{path}"]
    assert all(isinstance(s, RankerReward) for s in scorers.values())
    with pytest.raises(SystemExit, match="Unknown scorer.*'learnt'.*learned:PATH"):
        bench.build_scorers(["learnt"], None, None)
