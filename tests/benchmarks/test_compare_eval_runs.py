import json

import pytest

from benchmarks.compare_eval_runs import compare_stores, main


def _write_store(root, sha="abc", ret=1.5, seeds=(97000, 97001)):
    cell = root / "episodes" / "PutCarrotOnPlate" / "sft__p-none"
    cell.mkdir(parents=True)
    for seed in seeds:
        result = {"spec": {"task": "PutCarrotOnPlate", "method": "sft", "seed": seed}, "success": True,
                  "partial_success": True, "ever_success": True, "steps": 60, "decisions": 60, "return": ret,
                  "final_reward": 0.5, "actions_sha1": sha, "timing": {"total_s": seed * 1e-3}, "commit": str(seed)}
        (cell / f"seed_{seed}.json").write_text(json.dumps(result))
    return root


def test_identical_stores_match_despite_timings(tmp_path, capsys):
    before = _write_store(tmp_path / "a")
    after = _write_store(tmp_path / "b")
    for path in (after / "episodes").rglob("*.json"):  # timings and commits differ between runs
        data = json.loads(path.read_text())
        data["timing"]["total_s"] += 1.0
        data["commit"] = "other"
        path.write_text(json.dumps(data))
    assert compare_stores(before, after) == []
    assert main([str(before), str(after)]) == 0
    assert "2 episodes compared: identical" in capsys.readouterr().out


def test_changed_actions_and_missing_episodes_are_reported(tmp_path):
    before = _write_store(tmp_path / "a")
    after = _write_store(tmp_path / "b", sha="def", seeds=(97000,))
    problems = compare_stores(before, after)
    assert any("seed_97001.json" in p and p.startswith("only in") for p in problems)
    assert any("actions_sha1: 'abc' -> 'def'" in p for p in problems)
    assert main([str(before), str(after)]) == 1


def test_a_folder_without_episodes_is_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="no folder"):
        compare_stores(tmp_path, tmp_path)
