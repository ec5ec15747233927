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


def test_saved_decisions_print_the_same_table_again(tmp_path, capsys):
    import numpy as np

    bench = load_benchmark("reward_agreement")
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
