"""experiments/object_head_alone.py: a few steps of the object head alone on short expert episodes."""

import re

import numpy as np
import pytest

from experiments import object_head_alone
from tiny_vla import tiny_vla

REPORT = re.compile(r"step +(\d+): source ([\d.]+) cm, target ([\d.]+) cm, approach (\S+) cm \((.*)\)  \[\d+ s\]")


def test_a_tiny_run_trains_the_head_and_reports_held_out_errors(expert_episodes, tmp_path, monkeypatch, capsys):
    from sitcom_gym.data.episodes import list_episodes, read_episode

    frames = sum(len(read_episode(path).actions) for path in list_episodes(expert_episodes))
    monkeypatch.setattr(object_head_alone, "HELD_OUT_BLOCK", 8)  # of the few frames, the first 8 are held out
    init = tiny_vla(image_size=32).save(tmp_path / "vla.pt")
    object_head_alone.main(["--data", str(expert_episodes), "--init", str(init), "--steps", "4", "--batch-size", "8",
                            "--lr", "0.01", "--eval-every", "2"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"{frames} frames of 4 episodes, 8 held out; start: {init}, l1 loss, batch 8, 1 threads"
    reports = [REPORT.fullmatch(line) for line in lines[1:]]
    assert all(reports) and [int(r.group(1)) for r in reports] == [0, 2, 4]
    source = [float(r.group(2)) for r in reports]
    assert all(np.isfinite(source)) and all(float(r.group(3)) > 0 for r in reports)
    assert source[-1] != source[0]  # the head was trained
    assert len(reports[0].group(5).split("  ")) == 4  # the approach error per task


def test_nothing_to_train_on_is_named(expert_episodes, tmp_path, capsys):
    init = tiny_vla(image_size=32).save(tmp_path / "vla.pt")
    with pytest.raises(SystemExit):
        object_head_alone.main(["--data", str(expert_episodes), "--init", str(init), "--steps", "1"])
    assert "all in the first held-out block of 500: nothing to train --steps 1 on" in capsys.readouterr().err
