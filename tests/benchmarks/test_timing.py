"""benchmarks/timing.py: how the speed benchmarks repeat and report their timings."""

import pytest

from benchmarks import timing


def test_repeat_times_warms_up_then_times_chunks_of_calls():
    calls = []
    times = timing.repeat_times(calls.append, repeats=5, calls=3, warmup=2)
    assert calls == [0, 1] + [0, 1, 2] * 5  # the warm-up calls, then each chunk's
    assert len(times) == 5 and all(t >= 0 for t in times)


def test_median_and_min():
    assert timing.median_min([3.0, 1.0, 2.0, 5.0, 4.0]) == (3.0, 1.0)


def test_fewer_repeats_than_a_median_needs_are_refused():
    assert timing.check_repeats(timing.MIN_REPEATS) == timing.MIN_REPEATS
    with pytest.raises(SystemExit, match="--repeats must be >= 5.*got 4"):
        timing.check_repeats(4)
