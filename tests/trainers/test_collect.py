"""Data collection: success filter, tagged failures, and resume after an interruption."""

import json

import numpy as np
import pytest

from sitcom_gym.data.episodes import list_episodes, read_episode
from sitcom_gym.trainers import collect
from sitcom_gym.trainers.common import make_config


def config(out, **kw):
    values = dict(out=str(out), tasks=["stack_green_on_yellow"], episodes_per_task=2, max_attempts_per_task=4,
                  noise=0.3, keep_failures=True, seed=7, image_size=32)
    values.update(kw)
    return make_config(collect.CollectConfig, values)


def test_collect_keeps_tagged_failures_and_filters_successes(tmp_path):
    summary = collect.collect(config(tmp_path / "all"))
    eps = [read_episode(p) for p in list_episodes(tmp_path / "all")]
    assert len(eps) == 2 and summary["stack_green_on_yellow"]["kept"] == 2
    assert all(ep.meta["success"] == ep.success and ep.meta["task"] == "stack_green_on_yellow" for ep in eps)
    assert eps[0].images.shape[1:] == (32, 32, 3)
    only_successes = collect.collect(config(tmp_path / "succ", keep_failures=False, noise=0.0))
    assert only_successes["stack_green_on_yellow"]["successes"] == 2
    assert all(read_episode(p).success for p in list_episodes(tmp_path / "succ"))


def test_interrupted_collection_resumes_to_the_same_dataset(tmp_path, monkeypatch):
    full = tmp_path / "full"
    collect.collect(config(full))

    part = tmp_path / "part"
    import sitcom_gym.data.record as record

    real_record, calls = record.record_episode, []

    def crash_on_second(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt  # as if the run were stopped mid-episode
        return real_record(*args, **kwargs)

    monkeypatch.setattr(record, "record_episode", crash_on_second)
    with pytest.raises(KeyboardInterrupt):
        collect.collect(config(part))
    assert len(list_episodes(part)) == 1
    monkeypatch.setattr(record, "record_episode", real_record)
    collect.collect(config(part))

    a, b = list_episodes(full), list_episodes(part)
    assert [p.name for p in a] == [p.name for p in b]
    for pa, pb in zip(a, b):
        np.testing.assert_array_equal(read_episode(pa).images, read_episode(pb).images)
        np.testing.assert_array_equal(read_episode(pa).actions, read_episode(pb).actions)
    attempts = [json.loads(l) for l in (part / "attempts.jsonl").read_text().splitlines()]
    assert len({(r["task"], r["seed"]) for r in attempts}) == len(attempts)


def test_bad_config_is_rejected():
    with pytest.raises(ValueError, match="Unknown task"):
        make_config(collect.CollectConfig, {"tasks": ["fold_laundry"]})
    with pytest.raises(ValueError, match="Unknown config key"):
        make_config(collect.CollectConfig, {"episodes": 3})
