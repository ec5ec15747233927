"""experiments/execute_sweep_plot.py on two hand-written sitcom-eval reports."""

import json

import pytest

from experiments import execute_sweep_plot


def _report(folder, execute, successes):
    folder.mkdir()
    rows = [{"method": "sft", "execute": None, "tasks": {"A": {"success": 0.0, "episodes": 2}}},
            {"method": "sitcom-wm", "execute": execute,
             "tasks": {name: {"success": s, "episodes": 2} for name, s in zip("AB", successes)}}]
    (folder / "results.json").write_text(json.dumps({"rows": rows}))


def test_table_and_plot_from_reports(tmp_path, capsys):
    _report(tmp_path / "k1", "1", [0.5, 1.0])
    _report(tmp_path / "kplan", "plan", [0.0, 0.5])
    table = execute_sweep_plot.main(
        [str(tmp_path / "kplan"), str(tmp_path / "k1"), "--out", str(tmp_path / "plot.png")])
    assert table == {"sitcom-wm": {"1": (75.0, 4), "plan": (25.0, 4)}}
    printed = capsys.readouterr().out
    assert "| sitcom-wm | 75.0 (4) | 25.0 (4) |" in printed  # k=1 before the whole plan
    assert (tmp_path / "plot.png").stat().st_size > 0


def test_missing_report_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        execute_sweep_plot.main([str(tmp_path / "nowhere")])
