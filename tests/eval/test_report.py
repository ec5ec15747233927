"""Aggregation, tables and sweep plots from synthetic episode results; spec naming; candidate frames."""

import numpy as np
import pytest

from sitcom_gym.eval import report
from sitcom_gym.eval.methods import EpisodeSpec, check_method, task_suffix
from sitcom_gym.eval.runner import candidate_frames


def fake(task, method, seed, success, partial, n=None, horizon=None, per_action=0.1, planning=None,
         commit="0123456789abcdef0123456789abcdef01234567"):
    planned = n is not None
    spec = EpisodeSpec(task=task, method=method, seed=seed, policy="sft" if planned else None, num_candidates=n,
                       horizon=horizon, temperature=1.0 if planned else None, execute="plan" if planned else None)
    return {"spec": spec.to_dict(), "success": success, "partial_success": partial, "videos": [], "commit": commit,
            "timing": {"per_action_s": per_action, "per_decision_s": per_action,
                       "planning_per_decision_s": planning}}


def test_aggregate_rates_per_task_and_average():
    results = [fake("PutCarrotOnPlate", "sft", 100000, True, True), fake("PutCarrotOnPlate", "sft", 100001, False, True),
               fake("PutSpoonOnTowel", "sft", 100000, False, False), fake("PutSpoonOnTowel", "sft", 100001, False, True),
               fake("PutCarrotOnPlate", "sitcom-envsim", 100000, True, True, n=5, horizon=10, planning=2.0)]
    rows = report.aggregate(results, tasks=["PutCarrotOnPlate", "PutSpoonOnTowel"])
    sft, envsim = rows
    assert sft["label"] == "sft" and envsim["label"] == "sitcom-envsim n=5 l=10"
    assert sft["tasks"]["PutCarrotOnPlate"]["success"] == 0.5 and sft["tasks"]["PutSpoonOnTowel"]["success"] == 0.0
    assert sft["average"]["success"] == 0.25 and sft["average"]["partial_success"] == 0.75
    assert sft["average"]["episodes"] == 4 and sft["average"]["planning_per_decision_s"] is None
    assert list(envsim["tasks"]) == ["PutCarrotOnPlate"] and envsim["average"]["planning_per_decision_s"] == 2.0

    table = report.format_table(rows, ["PutCarrotOnPlate", "PutSpoonOnTowel"])
    assert "25.0 (75.0)" in table and "50.0 (100.0)" in table
    md = report.format_markdown(rows, ["PutCarrotOnPlate", "PutSpoonOnTowel"])
    assert "| sitcom-envsim n=5 l=10 | 100.0 (100.0) | - | 100.0 (100.0) |" in md
    assert md.splitlines()[0].endswith("| episodes | commit |") and md.splitlines()[2].endswith("| 4 | 0123456789ab |")
    lines = report.csv_text(rows).splitlines()
    assert len(lines) == 1 + 3 + 2  # header, sft (2 tasks + average), envsim (1 task + average)
    assert lines[0].endswith(",commit") and lines[1].endswith(",0123456789abcdef0123456789abcdef01234567")


def test_paired_gaps_compare_each_row_with_sft_seed_by_seed():
    outcomes = {"sft": [1, 0, 0, 0], "sitcom-envsim": [1, 1, 1, 0]}
    results = [fake(task, method, 100000 + i, bool(ok), True, **({} if method == "sft" else dict(n=5, horizon=10)))
               for task in ("PutCarrotOnPlate", "PutSpoonOnTowel")
               for method, row in outcomes.items() for i, ok in enumerate(row)]
    results.append(fake("PutCarrotOnPlate", "sitcom-envsim", 100009, True, True, n=5, horizon=10))  # sft lacks it
    results.append(fake("PutCarrotOnPlate", "sitcom-envsim", 100001, False, True, n=3, horizon=10))  # its own row
    envsim, envsim_n3 = report.paired_gaps(results)
    # Differences per episode: 0, 1, 1, 0 on each task -> mean 0.5, sd 0.5345 over 8 pairs.
    assert envsim["label"] == "sitcom-envsim n=5 l=10" and envsim["baseline"] == "sft" and envsim["pairs"] == 8
    assert envsim["gap"] == 0.5 and envsim["stderr"] == pytest.approx(np.std([0, 1, 1, 0] * 2, ddof=1) / np.sqrt(8))
    assert envsim_n3 == {"label": "sitcom-envsim n=3 l=10", "baseline": "sft", "pairs": 1, "gap": 0.0, "stderr": None}
    assert report.format_gaps([envsim, envsim_n3], bullet="- ") == (
        "- sitcom-envsim n=5 l=10 - sft: +50.0 points, paired standard error 18.9 (8 episodes)\n"
        "- sitcom-envsim n=3 l=10 - sft: +0.0 points, paired standard error n/a (1 episodes)\n")
    assert report.paired_gaps([r for r in results if r["spec"]["method"] != "sft"]) == []
    with pytest.raises(ValueError, match="sft played episode .*'seed': 100000.* twice"):
        report.paired_gaps(results + [fake("PutCarrotOnPlate", "sft", 100000, True, True)])
    with pytest.raises(ValueError, match="A row played episode .*'seed': 100001.* twice"):
        report.paired_gaps(results + [fake("PutCarrotOnPlate", "sitcom-envsim", 100001, False, True, n=3, horizon=10)])


def test_paired_run_gaps_compare_the_same_row_of_two_runs(tmp_path, capsys):
    import dataclasses
    import json

    def run(outcomes, world_model):
        results = []
        for method, row in outcomes.items():
            for i, ok in enumerate(row):
                r = fake("PutCarrotOnPlate", method, 100000 + i, bool(ok), True,
                         **({} if method == "sft" else dict(n=5, horizon=10)))
                if method != "sft":
                    r["spec"] = dataclasses.asdict(EpisodeSpec(**{**r["spec"], "world_model": world_model}))
                results.append(r)
        return results

    shipped = run({"sft": [1, 0, 0, 0], "sitcom-wm": [1, 0, 0, 1]}, "shipped.pt")
    new = run({"sft": [1, 0, 0, 0], "sitcom-wm": [1, 1, 1, 0], "sitcom-envsim": [1, 1, 1, 1]}, "new.pt")
    sft, wm = report.paired_run_gaps(shipped, new, baseline="shipped")
    assert sft == {"label": "sft", "baseline": "shipped", "pairs": 4, "gap": 0.0, "stderr": 0.0}
    # per episode 0, +1, +1, -1: the world models differ, the rows still pair
    assert wm["label"] == "sitcom-wm n=5 l=10" and wm["pairs"] == 4 and wm["gap"] == 0.25
    assert wm["stderr"] == pytest.approx(np.std([0, 1, 1, -1], ddof=1) / 2)
    # no envsim row in the baseline run: nothing to pair it with
    assert [g["label"] for g in report.paired_run_gaps(shipped, new)] == ["sft", "sitcom-wm n=5 l=10"]
    with pytest.raises(ValueError, match="baseline run played episode .*100000.* twice in one row"):
        report.paired_run_gaps(shipped + shipped[:1], new)
    # without the method among the matched fields, another method's row of the same n and horizon pairs
    envsim_only = [r for r in new if r["spec"]["method"] == "sitcom-envsim"]
    wm_only = [r for r in shipped if r["spec"]["method"] == "sitcom-wm"]
    (gap,) = report.paired_run_gaps(envsim_only, wm_only, match=("num_candidates", "horizon"))
    assert gap["label"] == "sitcom-wm n=5 l=10" and gap["gap"] == -0.5  # 1, 0, 0, 1 against 1, 1, 1, 1
    assert report.paired_run_gaps(envsim_only, wm_only) == []
    with pytest.raises(ValueError, match=r"Cannot match rows by \['seed'\]"):
        report.paired_run_gaps(shipped, new, match=("seed",))
    for bad in ((), "method"):
        with pytest.raises(ValueError, match="match must be a non-empty sequence of row fields"):
            report.paired_run_gaps(shipped, new, match=bad)
    # two rows the matched fields cannot tell apart are refused, even on different seeds
    other_seeds = [dict(r, spec={**r["spec"], "seed": r["spec"]["seed"] + 50, "world_model": "other.pt"})
                   for r in shipped if r["spec"]["method"] == "sitcom-wm"]
    with pytest.raises(ValueError, match=r"compared run has rows \['sitcom-wm n=5 l=10', 'sitcom-wm n=5 l=10'\]"):
        report.paired_run_gaps(shipped, new + other_seeds)
    with pytest.raises(ValueError, match="compared run played episode .*100000.* twice in one row"):
        report.paired_run_gaps(shipped, new + new[:1])

    for name, results in (("shipped", shipped), ("new", new)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "results.json").write_text(json.dumps({"episodes": results}))
    assert report.main([str(tmp_path / "shipped"), str(tmp_path / "new" / "results.json")]) == 0
    assert "sitcom-wm n=5 l=10 - " + str(tmp_path / "shipped") + ": +25.0 points, paired standard error 47.9 (4 " \
        in capsys.readouterr().out
    with pytest.raises(FileNotFoundError, match="No sitcom-eval results at .*missing"):
        report.main([str(tmp_path / "missing"), str(tmp_path / "new")])
    (tmp_path / "envsim.json").write_text(json.dumps({"episodes": envsim_only}))
    assert report.main([str(tmp_path / "envsim.json"), str(tmp_path / "shipped"), "--match", " num_candidates , horizon"]) == 0
    assert "sitcom-wm n=5 l=10 - " + str(tmp_path / "envsim.json") + ": -50.0 points" in capsys.readouterr().out
    capsys.readouterr()
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "results.json").write_text(json.dumps({"episodes": []}))
    assert report.main([str(tmp_path / "shipped"), str(tmp_path / "empty")]) == 1
    assert "No row of" in capsys.readouterr().out
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(ValueError, match="bad.json is not a sitcom-eval results.json"):
        report.load_run_results(tmp_path / "bad.json")


def test_grasp_statistics_of_an_episode():
    from sitcom_gym.eval.runner import grasp_statistics

    held = [False, True, True, False, True, False]
    actions = np.zeros((6, 7), np.float32)
    actions[:, 6] = [1, -1, -1, 1, -1, -1]  # close, open, close: three sign changes
    stats = grasp_statistics([{"is_grasped": h} for h in held], actions)
    assert stats == {"ever_grasped": True, "steps_held": 3, "releases": 2, "gripper_flips": 3}
    assert grasp_statistics([{"is_grasped": False}], actions[:1])["ever_grasped"] is False


def test_a_row_names_every_commit_its_episodes_ran_on():
    results = [fake("PutCarrotOnPlate", "sft", 100000, True, True, commit="a" * 40 + "+dirty"),
               fake("PutCarrotOnPlate", "sft", 100001, True, True, commit="b" * 40),
               fake("PutSpoonOnTowel", "sft", 100000, True, True, commit="unknown")]
    (row,) = report.aggregate(results)
    assert row["commit"] == f"{'a' * 40}+dirty, {'b' * 40}, unknown"
    table = report.format_table([row], ["PutCarrotOnPlate", "PutSpoonOnTowel"])
    assert table.splitlines()[2].endswith(f"{'a' * 12}+dirty, {'b' * 12}, unknown")


def test_sweep_plots_are_written(tmp_path):
    results = [fake("PutCarrotOnPlate", "sft", 100000, False, True)]
    for n, p in [(1, 0.1), (5, 0.4), (10, 0.8)]:
        results.append(fake("PutCarrotOnPlate", "sitcom-envsim", 100000, n > 1, True, n=n, horizon=10, planning=p))
    for h in (1, 3):
        results.append(fake("PutCarrotOnPlate", "sitcom-wm", 100000, h > 1, True, n=5, horizon=h, planning=0.2))
    made = report.plot_sweeps(report.aggregate(results), tmp_path)
    assert sorted(made) == ["planning_time_vs_n", "success_vs_horizon", "success_vs_n"]
    for path in made.values():
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    series = report._series(report.aggregate(results), "num_candidates")
    assert list(series) == ["sitcom-envsim l=10"] and [x for x, _ in series["sitcom-envsim l=10"]] == [1, 5, 10]


def test_spec_slugs_are_unique_and_safe():
    a = EpisodeSpec("PutCarrotOnPlate", "sitcom-wm", 100000, policy="sft", num_candidates=5, horizon=10,
                    temperature=1.0, execute="plan")
    b = EpisodeSpec("PutCarrotOnPlate", "sitcom-wm", 100000, policy="sft", num_candidates=5, horizon=10,
                    temperature=0.5, execute="plan")
    c = EpisodeSpec("PutCarrotOnPlate", "import:my.mod:Factory", 100000)
    assert len({a.cell_slug(), b.cell_slug(), c.cell_slug()}) == 3
    assert "/" not in c.cell_slug() and ":" not in c.cell_slug()
    assert EpisodeSpec.from_dict(a.to_dict()) == a
    # greedy rollouts have one spelling: 0 and None are the same spec, the same result file
    greedy = EpisodeSpec("PutCarrotOnPlate", "sitcom-wm", 100000, policy="sft", num_candidates=5, horizon=10,
                         temperature=1.0, execute="plan", rollout_temperature=0.0)
    assert greedy == a and greedy.rollout_temperature is None and greedy.cell_slug() == a.cell_slug()
    sampled = EpisodeSpec.from_dict({**a.to_dict(), "rollout_temperature": 0.5})
    assert sampled.cell_slug() == a.cell_slug() + "__rt0.5" and EpisodeSpec.from_dict(sampled.to_dict()) == sampled


def test_names_are_checked():
    assert task_suffix("WidowX-PutEggplantInBasket-v0") == task_suffix("put_eggplant_in_basket") == "PutEggplantInBasket"
    with pytest.raises(ValueError, match="Unknown task"):
        task_suffix("carrot")
    with pytest.raises(ValueError, match="must look like"):
        check_method("import:nocolon")
    with pytest.raises(ValueError, match="has no attribute 'Nope'"):
        check_method("import:sitcom_gym.envs.expert:Nope")


def test_candidate_frames_mark_the_chosen_rollout():
    rng = np.random.default_rng(0)
    rollouts = rng.integers(0, 255, (3, 4, 16, 16, 3), dtype=np.uint8)
    real = [np.zeros((16, 16, 3), np.uint8)] * 10
    frames = candidate_frames([(0, 2, rollouts, 1, np.array([0.1, 0.9, 0.3]))], real, scale=2)
    assert len(frames) == 4
    panel = 16 * 2 + 6
    assert frames[0].shape == (14 + panel, 4 * panel, 3)
    chosen_border = frames[0][14 + 1, 2 * panel + panel // 2]  # top border of candidate #1
    other_border = frames[0][14 + 1, 1 * panel + panel // 2]
    assert tuple(chosen_border) == (0, 200, 0) and tuple(other_border) == (110, 110, 110)


def test_stored_result_is_reused_only_while_its_checkpoints_are_unchanged(tmp_path):
    from sitcom_gym.eval.runner import load_result, store_key, store_result

    ckpt = tmp_path / "wm.pt"
    ckpt.write_bytes(b"weights v1")
    spec = EpisodeSpec("PutCarrotOnPlate", "sitcom-wm", 100000, policy="random", num_candidates=2, horizon=2,
                       temperature=1.0, execute="plan", world_model=str(ckpt))
    result = {**store_key(spec), "spec": spec.to_dict(), "success": True}
    store_result(tmp_path / "out", spec, result, {})
    assert load_result(tmp_path / "out", spec) == result
    other_seed = EpisodeSpec.from_dict({**spec.to_dict(), "seed": 100001})
    assert load_result(tmp_path / "out", other_seed) is None
    ckpt.write_bytes(b"weights v2, retrained")
    assert load_result(tmp_path / "out", spec) is None  # a retrained model reruns the episode


def test_video_options_do_not_change_the_identity_of_a_result(tmp_path):
    from sitcom_gym.eval.runner import load_result, store_key, store_result

    with_video = EpisodeSpec("PutCarrotOnPlate", "expert", 100000, video=True, video_decisions=(0, 3))
    without = EpisodeSpec("PutCarrotOnPlate", "expert", 100000, video=False)
    result = {**store_key(with_video), "spec": with_video.to_dict(), "videos": ["videos/x.mp4"]}
    store_result(tmp_path, with_video, result, {})
    assert load_result(tmp_path, without) == result
    store_result(tmp_path, without, {**result, "spec": without.to_dict(), "videos": []}, {})
    assert load_result(tmp_path, with_video) is None  # the video is wanted but was never made


def test_the_code_digest_covers_the_episode_code_and_follows_every_edit(tmp_path, monkeypatch):
    from sitcom_gym.eval import runner

    files = runner.code_files()
    for expected in ("sitcom_gym.envs/base.py", "sitcom_gym.envs/tasks/put_carrot_on_plate.py",
                     "sitcom_gym.policies/vla.py", "sitcom_gym.planning/envsim.py",
                     "sitcom_gym.world_model/dynamics.py", "sitcom_gym.wrapper.py", "sitcom_gym.eval.methods.py"):
        assert expected in files, expected
    (tmp_path / "episode_code_probe").mkdir()
    probe = tmp_path / "episode_code_probe" / "__init__.py"
    probe.write_text("GAIN = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(runner, "EPISODE_CODE", runner.EPISODE_CODE + ("episode_code_probe",))
    before = runner.code_digest()
    assert before == runner.code_digest() and before != runner.code_digest(runner.EPISODE_CODE[:-1])
    import os

    probe.write_text("GAIN = 2\n")  # same size; an edit moves the mtime, which keys the hash cache
    os.utime(probe, ns=(probe.stat().st_atime_ns, probe.stat().st_mtime_ns + 1))
    assert runner.code_digest() != before


def test_a_store_made_with_other_episode_code_is_recomputed(tmp_path, monkeypatch):
    import json
    import os

    from sitcom_gym.eval import runner

    (tmp_path / "episode_code_probe").mkdir()
    probe = tmp_path / "episode_code_probe" / "__init__.py"
    probe.write_text("VERSION = 'a'\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(runner, "EPISODE_CODE", runner.EPISODE_CODE + ("episode_code_probe",))
    calls = []
    real = runner.run_episode
    monkeypatch.setattr(runner, "run_episode", lambda spec: calls.append(spec.seed) or real(spec))
    spec = EpisodeSpec("PutCarrotOnPlate", "random", 100000)
    (first,) = runner.run_specs([spec], tmp_path / "store")
    assert calls == [100000] and first["code"] == runner.code_digest()
    assert runner.run_specs([spec], tmp_path / "store") == [first] and calls == [100000]  # same key: reused
    probe.write_text("VERSION = 'b'\n")
    os.utime(probe, ns=(probe.stat().st_atime_ns, probe.stat().st_mtime_ns + 1))
    (second,) = runner.run_specs([spec], tmp_path / "store")
    assert calls == [100000, 100000] and second["code"] != first["code"]  # changed key: recomputed
    stored = json.loads(runner.result_path(tmp_path / "store", spec).read_text())
    assert stored["code"] == second["code"]


@pytest.mark.parametrize("library", ["mujoco", "torch", "gymnasium"])
def test_the_store_key_follows_the_library_versions(tmp_path, monkeypatch, library):
    import importlib

    from sitcom_gym.eval import runner

    spec = EpisodeSpec("PutCarrotOnPlate", "expert", 100000)
    key = runner.store_key(spec)
    assert runner.store_key(spec) == key  # identical inputs, identical key
    installed = importlib.import_module(library).__version__
    assert key["environment"][library] == str(installed)
    runner.store_result(tmp_path, spec, {**key, "spec": spec.to_dict()}, {})
    assert runner.load_result(tmp_path, spec) is not None
    monkeypatch.setattr(importlib.import_module(library), "__version__", f"{installed}.upgraded")
    assert runner.store_key(spec)["environment"] == {**key["environment"], library: f"{installed}.upgraded"}
    assert runner.load_result(tmp_path, spec) is None  # an upgrade reruns the episode


def test_the_store_key_follows_the_robot_model_files(tmp_path, monkeypatch):
    import os
    import shutil
    from pathlib import Path

    from sitcom_gym.eval import runner

    shipped = runner.robot_model_digest()
    assert shipped != "missing" and shipped == runner.robot_model_digest()
    copy = tmp_path / "menagerie"
    shutil.copytree(Path(os.environ["MENAGERIE_ROOT"]) / "trossen_wx250s", copy / "trossen_wx250s")
    monkeypatch.setenv("MENAGERIE_ROOT", str(copy))
    assert runner.robot_model_digest() == shipped  # the same files elsewhere: the same key
    xml = copy / "trossen_wx250s" / "wx250s.xml"
    xml.write_text(xml.read_text().replace("<mujoco", "<mujoco ", 1))  # one byte more in the arm's XML
    assert runner.robot_model_digest() not in (shipped, "missing")


def test_results_record_the_commit_they_ran_on(monkeypatch):
    import re
    import subprocess
    from pathlib import Path

    from sitcom_gym.eval import runner

    commit = runner.code_commit()
    assert re.fullmatch(r"[0-9a-f]{40}(\+dirty)?|unknown", commit)
    root = Path(runner.__file__).resolve().parents[2]
    head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True)
    if head.returncode == 0:  # run from a git checkout: its HEAD
        assert commit.split("+")[0] == head.stdout.strip()

    def no_git(*args, **kwargs):
        raise FileNotFoundError("git")

    monkeypatch.setattr(runner, "_COMMITS", {})
    monkeypatch.setattr(runner.subprocess, "run", no_git)
    assert runner.code_commit() == "unknown"
