"""The checkpoint pipeline: a tiny end-to-end run of the real recipe, resuming, and bad input.

The real stages run once, on configs/pipeline_tiny.yaml (the recipe of configs/pipeline.yaml on a
budget of a few episodes and steps). The pipeline's own logic (skipping, changed inputs, kills) is
tested on ``pipeline_toy``, a cheap resumable stand-in stage.
"""

import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

import sitcom_gym
from sitcom_gym.trainers import pipeline
from sitcom_gym.trainers.pipeline import PipelineError

REPO = Path(__file__).resolve().parents[2]
TINY = REPO / "configs" / "pipeline_tiny.yaml"
SHIPPED = Path(sitcom_gym.__file__).resolve().parent / "checkpoints"
HERE = Path(__file__).resolve().parent


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def run_cli(*args, env=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "sitcom_gym.trainers.pipeline", *map(str, args)], capture_output=True,
                          text=True, env=env, timeout=timeout)


# ---------------------------------------------------------------------- the real recipe, tiny
def test_tiny_pipeline_builds_every_checkpoint_and_installs_only_when_asked(tmp_path):
    from sitcom_gym.planning.reward_model import load_reward_model
    from sitcom_gym.planning.reward_ranker import load_reward_ranker
    from sitcom_gym.policies.vla import VLAPolicy
    from sitcom_gym.world_model.dynamics import DynamicsModel

    shipped_before = {p.name: sha256(p) for p in SHIPPED.glob("*.pt")}
    work, installed = tmp_path / "work", tmp_path / "installed"
    first = run_cli("--config", TINY, "--work-dir", work, "--quiet")
    assert first.returncode == 0, first.stderr[-3000:]
    records = {p.parent.name: json.loads(p.read_text()) for p in (work / "outputs/pipeline").glob("*/record.json")}
    assert len(records) == 33 and all(r["status"] == "done" for r in records.values())
    assert not installed.exists()  # nothing is installed unless asked

    second = run_cli("--config", TINY, "--work-dir", work, "--install", "--install-dir", installed)
    assert second.returncode == 0, second.stderr[-3000:]
    plan_lines = [line for line in second.stderr.splitlines() if line.startswith("pipeline:   ")]
    assert len(plan_lines) == 38 and all(" skip " in line for line in plan_lines[:33]), second.stderr
    assert all(" optional " in line for line in plan_lines[33:])  # the optional group did not run
    assert "done in" not in second.stderr  # every stage was skipped: nothing ran again
    assert {json.loads(p.read_text())["finished"] for p in (work / "outputs/pipeline").glob("*/record.json")} == {
        r["finished"] for r in records.values()}

    manifest = json.loads((installed / "MANIFEST.json").read_text())
    assert set(manifest) == {"vla_base.pt", "vla_sft.pt", "vla_sft_imagination.pt", "dynamics_base.pt",
                             "dynamics_finetuned.pt", "reward_ranker.pt", "reward_model.pt"}
    for name, entry in manifest.items():
        assert entry["sha256"] == sha256(installed / name)
        assert entry["sha256"] == sha256(work / entry["source"])
        card = (installed / entry["card"]).read_text()
        assert entry["sha256"] in card and f"stage `{entry['stage']}`" in card
    assert VLAPolicy.load(installed / "vla_sft.pt").model.config.object_head
    assert VLAPolicy.load(installed / "vla_sft_imagination.pt").model.config.object_head
    VLAPolicy.load(installed / "vla_base.pt")
    world_model = DynamicsModel.from_checkpoint(installed / "dynamics_finetuned.pt").config
    assert (world_model.arch, world_model.arm_input, world_model.background, world_model.history,
            world_model.proprio_hidden) == ("conv_film", "sim", True, True, 512)
    assert DynamicsModel.from_checkpoint(installed / "dynamics_base.pt").config.arch == "patch_transformer"
    load_reward_model(installed / "reward_model.pt")
    _, _, ranker = load_reward_ranker(installed / "reward_ranker.pt")
    # the ranker reads the candidate sets of both proposal policies (seeds 60000+ and 61000+)
    assert ranker["data"]["seeds"] == [60000, 61001] and ranker["data"]["candidates"] == 2
    assert [Path(f["path"]).name for f in ranker["data"]["files"]] == ["rank_train.npz", "rank_train_imagination.npz"]
    assert ranker["data"]["frames"] == ["rendered", "imagined"]  # the candidates were imagined too
    assert "- steps: 2" in (installed / "reward_ranker.md").read_text()
    assert "val_pair_order_accuracy" in (installed / "reward_model.md").read_text()
    card = (installed / "vla_sft.md").read_text()  # the SFT VLA after its DAgger fine-tune (3 steps)
    assert "- step: 3" in card and "stage `vla_dagger`" in card
    card = (installed / "vla_sft_imagination.md").read_text()  # the SFT VLA after its imagination fine-tune (2 steps)
    assert "- step: 2" in card and "stage `vla_imagination`" in card
    assert {p.name: sha256(p) for p in SHIPPED.glob("*.pt")} == shipped_before
    assert not (SHIPPED / "MANIFEST.json").exists()


def test_the_recipe_matches_the_configs_recorded_in_the_shipped_checkpoints(tmp_path):
    diffs = pipeline.compare_with_installed(pipeline.load_pipeline(REPO / "configs/pipeline.yaml", tmp_path))
    for name in ("vla_base.pt", "vla_sft.pt", "dynamics_base.pt", "dynamics_finetuned.pt", "reward_ranker.pt"):
        assert diffs[name] == [], (name, diffs[name])
    # The shipped reward model was trained when max_seed defaulted to 99999; the trainer now refuses
    # seeds >= 90000. Its data (sim_mixed, sim_expert: collect seeds below 40000) has no episode in
    # 89999 < seed <= 99999, so both settings select the same episodes.
    assert diffs["reward_model.pt"] == ["max_seed: shipped 99999, pipeline 89999"], diffs["reward_model.pt"]
    # The ranker records its data's seeds and candidate count, not the collection's config: those
    # are compared with the reward_candidates stage.
    import torch

    data = torch.load(SHIPPED / "reward_ranker.pt", weights_only=False)["data"]
    stages = [s for s in pipeline.load_pipeline(REPO / "configs/pipeline.yaml", tmp_path).stages
              if s.name in ("reward_candidates", "reward_candidates_imagination")]
    assert [s.args["out"] for s in stages] == [f["path"] for f in data["files"]]
    assert all(f["used"] == f["decisions"] for f in data["files"]) and data["decisions"] == sum(
        f["used"] for f in data["files"])
    seeds = [(s.args["first_seed"], s.args["first_seed"] + s.args["episodes_per_task"] - 1) for s in stages]
    assert data["seeds"] == [min(a for a, _ in seeds), max(b for _, b in seeds)]
    assert {s.args.get("num_candidates", 5) for s in stages} == {data["candidates"]} and len(data["tasks"]) == 4


def tiny_with(tmp_path, overrides) -> Path:
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"base": str(TINY), "overrides": overrides}))
    return path


def test_config_field_of_the_wrong_type_names_the_stage_and_value(tmp_path):
    bad = tiny_with(tmp_path, {"vla_base": {"args": {"steps": "many"}}})
    with pytest.raises(PipelineError, match=r"Stage 'vla_base'.*'steps' expects int, got 'many'"):
        pipeline.run(["--config", bad, "--work-dir", tmp_path, "--dry-run"])
    bad = tiny_with(tmp_path, {"dynamics_conv": {"expected_minutes": "soon"}})
    with pytest.raises(PipelineError, match=r"Stage 'dynamics_conv'.*'expected_minutes' expects float, got 'soon'"):
        pipeline.run(["--config", bad, "--work-dir", tmp_path, "--dry-run"])
    bad = tiny_with(tmp_path, {"vla_sft": {"args": {"init_from": "sitcom_gym/checkpoints/vla_base.pt"}}})
    with pytest.raises(PipelineError, match=r"Stage 'vla_sft': field 'init_from'.*reads the shipped checkpoints"):
        pipeline.run(["--config", bad, "--work-dir", tmp_path, "--dry-run"])
    bad = tiny_with(tmp_path, {"wm_sft_t1": {"args": {"policy": "sft"}}})  # the shipped SFT by name
    with pytest.raises(PipelineError, match=r"Stage 'wm_sft_t1': field 'policy' = 'sft'"):
        pipeline.run(["--config", bad, "--work-dir", tmp_path, "--dry-run"])
    bad = tiny_with(tmp_path, {"reward_candidates": {"args": {"world_model": "finetuned"}}})
    with pytest.raises(PipelineError, match=r"Stage 'reward_candidates': field 'world_model' = 'finetuned'"):
        pipeline.run(["--config", bad, "--work-dir", tmp_path, "--dry-run"])
    bad = tiny_with(tmp_path, {"reward_ranker": {"args": {"locator": "sft"}}})
    with pytest.raises(PipelineError, match=r"Stage 'reward_ranker': field 'locator' = 'sft'"):
        pipeline.run(["--config", bad, "--work-dir", tmp_path, "--dry-run"])
    bad = tiny_with(tmp_path, {"no_such_stage": {"args": {}}})
    with pytest.raises(PipelineError, match="no_such_stage"):
        pipeline.run(["--config", bad, "--work-dir", tmp_path, "--dry-run"])
    assert not (tmp_path / "outputs").exists()


def test_dry_run_of_the_real_pipeline_lists_every_stage_with_its_expected_time(tmp_path, capsys):
    actions = pipeline.run(["--config", REPO / "configs/pipeline.yaml", "--work-dir", tmp_path, "--dry-run"])
    assert len(actions) == 33 and set(actions.values()) == {"run", "wait"}
    err = capsys.readouterr().err
    assert "vla_sft_round0" in err and re.search(r"expected time for the stages to run: ~\d+ h \d+ min", err)
    assert len(re.findall(r" optional ~.*\(optional group gpu_world_model: --with gpu_world_model runs it\)", err)) == 5
    assert not (tmp_path / "outputs").exists()
    # the optional group: its four collections and the GPU world model, after every other stage
    with_gpu = pipeline.run(["--config", REPO / "configs/pipeline.yaml", "--work-dir", tmp_path, "--dry-run",
                             "--with", "gpu_world_model"])
    assert list(with_gpu)[:33] == list(actions) and list(with_gpu)[33:] == [
        "wm_gpu_envsim_t1", "wm_gpu_envsim_t2", "wm_gpu_wmplan_t1", "wm_gpu_sft_t1", "dynamics_gpu"]



def test_time_left_follows_slow_stages_without_one_short_stage_dominating():
    stages = [pipeline.Stage(name=n, expected_minutes=m) for n, m in [("collect", 2.5), ("train", 60), ("eval", 30)]]
    progress = pipeline.Progress(stages, quiet=True)
    assert progress.left() == pytest.approx(92.5 * 60)
    # A 2.5-minute collection that took 10 minutes (4x) moves the estimate of the rest by ~12%, not 4x.
    progress.finished.add("collect")
    progress.measured, progress.predicted = 600.0, 150.0
    assert 90 * 60 < progress.left() < 1.2 * 90 * 60
    # A long stage that ran 2x slow does move it: the evidence outweighs the prior.
    progress.finished.add("train")
    progress.measured, progress.predicted = 600.0 + 7200.0, 150.0 + 3600.0
    assert progress.left() > 1.5 * 30 * 60


# ---------------------------------------------------------------------- pipeline logic on a toy stage
@pytest.fixture
def toy(tmp_path, monkeypatch):
    """A two-stage toy pipeline (raw/data.txt -> a.txt -> b.txt) in tmp_path; ``toy.run(...)``."""
    monkeypatch.syspath_prepend(str(HERE))
    (tmp_path / "raw").mkdir()
    (tmp_path / "raw/data.txt").write_text("raw data\n")

    class Toy:
        root = tmp_path
        path = tmp_path / "toy.yaml"
        calls = tmp_path / "calls.jsonl"

        def write(self, runner="inprocess", a=None, b=None, **stage_b):
            stages = [
                {"name": "make_a", "module": "pipeline_toy", "config_class": "pipeline_toy:ToyConfig",
                 "args": {"inputs": ["raw/data.txt"], "out": "a.txt", **(a or {})}, "inputs": ["raw/data.txt"],
                 "outputs": ["a.txt"], "workdirs": ["a.txt.state"], "expected_minutes": 0.01},
                {"name": "make_b", "module": "pipeline_toy", "config_class": "pipeline_toy:ToyConfig",
                 "args": {"inputs": ["a.txt"], "out": "b.txt", **(b or {})}, "inputs": ["a.txt"],
                 "outputs": ["b.txt"], "workdirs": ["b.txt.state"], "expected_minutes": 0.01, **stage_b},
            ]
            self.path.write_text(yaml.safe_dump({"runner": runner, "heartbeat_s": 0.2, "stages": stages}))
            return self

        def run(self, *args):
            return pipeline.run(["--config", self.path, "--work-dir", self.root, "--quiet", *args])

        def starts(self):
            return [json.loads(line) for line in self.calls.read_text().splitlines()] if self.calls.exists() else []

    return Toy().write()


def test_resume_skips_done_stages_and_a_changed_input_is_an_error_naming_stage_and_input(toy):
    assert toy.run() == {"make_a": "run", "make_b": "run"}
    assert (toy.root / "b.txt").read_text() == "3 steps\n3 steps\nraw data\n"
    assert toy.run() == {"make_a": "skip", "make_b": "skip"} and len(toy.starts()) == 2

    (toy.root / "raw/data.txt").write_text("other data\n")
    with pytest.raises(PipelineError, match=r"Stage 'make_a': its config or inputs changed.*input raw/data.txt: sha256:"
                                            r".*--rerun make_a"):
        toy.run()
    assert len(toy.starts()) == 2  # found before anything ran
    assert toy.run("--rerun", "make_a") == {"make_a": "rerun", "make_b": "rerun"}  # b follows the rebuilt a
    assert (toy.root / "b.txt").read_text() == "3 steps\n3 steps\nother data\n"

    toy.write(b={"steps": 4})
    with pytest.raises(PipelineError, match=r"Stage 'make_b'.*config field steps: \(absent\) -> 4"):
        toy.run()
    (toy.root / "a.txt").write_text("edited by hand\n")
    toy.write()
    with pytest.raises(PipelineError, match=r"Stage 'make_a': output\(s\) \['a.txt'\] changed after the stage made"):
        toy.run()


def test_a_stage_recorded_before_a_config_field_was_renamed_is_still_done(toy, monkeypatch):
    import pipeline_toy

    toy.write(b={"steps": 4})
    assert toy.run() == {"make_a": "run", "make_b": "run"}
    path = toy.root / "outputs/pipeline/make_b/record.json"
    record = json.loads(path.read_text())
    record["config"]["count"] = record["config"].pop("steps")  # as written when the field was called count
    stage = pipeline.load_pipeline(toy.path, toy.root).stages[1]
    record["key"] = pipeline.stage_key(stage, record["config"], record["inputs"])
    path.write_text(json.dumps(record))
    with pytest.raises(PipelineError, match=r"config field count: 4 -> \(absent\)"):
        toy.run()  # without the rename declared, a changed config

    monkeypatch.setattr(pipeline_toy.ToyConfig, "RENAMED", {"count": "steps"}, raising=False)
    assert toy.run() == {"make_a": "skip", "make_b": "skip"}
    toy.write(b={"count": 4})  # a pipeline file still using the old name
    with pytest.warns(DeprecationWarning, match="ToyConfig field 'count' was renamed 'steps' in the args of stage"):
        assert toy.run() == {"make_a": "skip", "make_b": "skip"}
    toy.write(b={"count": 5})
    with pytest.warns(DeprecationWarning), pytest.raises(PipelineError, match=r"Stage 'make_b'.*config field steps: "
                                                                              r"4 -> 5"):
        toy.run()
    assert len(toy.starts()) == 2


def test_only_runs_the_named_stage_and_needs_its_inputs_to_exist(toy):
    with pytest.raises(PipelineError, match=r"Stage 'make_b': input\(s\) \['a.txt'\] do not exist \(--only runs no "
                                            r"other stage"):
        toy.run("--only", "make_b")
    assert toy.run("--only", "make_a") == {"make_a": "run"}
    assert not (toy.root / "b.txt").exists()
    assert toy.run("--only", "make_b") == {"make_b": "run"} and len(toy.starts()) == 2
    with pytest.raises(PipelineError, match=r"--only names unknown stage\(s\) \['make_c'\]"):
        toy.run("--only", "make_c")
    with pytest.raises(PipelineError, match=r"--rerun names stage\(s\) \['make_a'\] that --only leaves out"):
        toy.run("--only", "make_b", "--rerun", "make_a")
    with pytest.raises(PipelineError, match=r"--only runs the stages it names and nothing else"):
        toy.run("--only", "make_b", "--install")


def test_an_optional_stage_runs_only_with_its_group_or_when_named(toy, capsys):
    toy.write(optional="extra")  # make_b, which reads make_a's output
    assert toy.run() == {"make_a": "run"} and not (toy.root / "b.txt").exists()
    pipeline.run(["--config", toy.path, "--work-dir", toy.root, "--dry-run"])
    err = capsys.readouterr().err
    assert "2 stages (1 in optional groups ['extra'])" in err
    assert re.search(r"  2 make_b optional ~ +1 s  \(optional group extra: --with extra runs it\)", err), err
    assert "expected time for the stages to run: ~0 s" in err  # make_a is done; make_b is not counted
    with pytest.raises(PipelineError, match=r"--with names unknown optional group\(s\) \['other'\]; groups: \['extra'\]"):
        toy.run("--with", "other")
    with pytest.raises(PipelineError, match=r"Stage 'make_b' is in optional group 'extra', which this run leaves out: "
                                            r"add --with extra"):
        toy.run("--rerun", "make_b")
    with pytest.raises(PipelineError, match=r"--only runs the stages it names, optional ones included; drop --with"):
        toy.run("--only", "make_b", "--with", "extra")
    assert toy.run("--with", "extra") == {"make_a": "skip", "make_b": "run"}
    assert (toy.root / "b.txt").read_text() == "3 steps\n3 steps\nraw data\n"
    assert toy.run() == {"make_a": "skip"} and toy.run("--only", "make_b") == {"make_b": "skip"}
    assert len(toy.starts()) == 2


def test_only_optional_stages_may_read_an_optional_stage_and_a_group_needs_the_groups_it_reads(toy):
    stages = yaml.safe_load(toy.write().path.read_text())
    stages["stages"][0]["optional"] = "extra"  # make_a optional, make_b (which reads it) always run
    toy.path.write_text(yaml.safe_dump(stages))
    with pytest.raises(PipelineError, match=r"Stage 'make_b' reads a.txt, an output of stage 'make_a' of optional group "
                                            r"'extra'; a stage that always runs cannot read it"):
        toy.run("--dry-run")
    stages["stages"][1]["optional"] = "more"
    toy.path.write_text(yaml.safe_dump(stages))
    with pytest.raises(PipelineError, match=r"Stage 'make_b' reads a.txt, an output of stage 'make_a' of optional group "
                                            r"'extra': add --with extra"):
        toy.run("--with", "more")
    assert toy.run("--with", "extra,more") == {"make_a": "run", "make_b": "run"}
    stages["stages"][1]["optional"] = "no spaces"
    toy.path.write_text(yaml.safe_dump(stages))
    with pytest.raises(PipelineError, match=r"Stage 'make_b'.*optional \(a group name\) must be letters"):
        toy.run()


def test_missing_data_folder_and_undeclared_inputs_are_errors_before_anything_runs(toy):
    toy.write(a={"inputs": ["raw/missing_folder"]})
    stages = yaml.safe_load(toy.path.read_text())
    stages["stages"][0]["inputs"] = ["raw/missing_folder"]
    toy.path.write_text(yaml.safe_dump(stages))
    with pytest.raises(PipelineError, match=r"Stage 'make_a': input raw/missing_folder does not exist .* no earlier "
                                            r"stage makes it"):
        toy.run()
    toy.write(inputs=[])  # make_b reads a.txt without listing it
    with pytest.raises(PipelineError, match=r"Stage 'make_b': field 'inputs' reads a.txt, an output of stage "
                                            r"'make_a', but 'inputs' does not list it"):
        toy.run()
    assert toy.starts() == []


def test_an_input_changing_while_its_stage_runs_is_an_error(toy):
    toy.write(b={"inputs": ["a.txt"], "touch_input": True})
    with pytest.raises(PipelineError, match=r"Stage 'make_b': input\(s\) \['a.txt'\] changed while the stage ran"):
        toy.run()
    record = json.loads((toy.root / "outputs/pipeline/make_b/record.json").read_text())
    assert record["status"] == "running"  # not marked done


def test_outputs_not_made_by_the_pipeline_are_not_taken_silently(toy):
    (toy.root / "a.txt").write_text("made by hand\n")
    with pytest.raises(PipelineError, match=r"Stage 'make_a': \['a.txt'\] already exist.*--adopt make_a"):
        toy.run()
    assert toy.run("--adopt", "make_a") == {"make_a": "adopt", "make_b": "run"}
    assert (toy.root / "b.txt").read_text() == "3 steps\nmade by hand\n"


def test_a_failed_stage_names_itself_and_resumes_at_its_step(toy):
    toy.write(b={"steps": 5, "fail_at": 3})
    with pytest.raises(PipelineError, match=r"Stage 'make_b' failed: RuntimeError: toy failure at step 3"):
        toy.run()
    assert (toy.root / "b.txt.state").read_text() == "3"
    with pytest.raises(PipelineError, match="Stage 'make_b' failed"):  # the same config resumes at step 3
        toy.run()
    assert [c["start"] for c in toy.starts() if c["out"] == "b.txt"] == [0, 3]


def test_a_killed_pipeline_resumes_at_the_stage_and_step_where_it_stopped(toy):
    toy.write(runner="subprocess", b={"steps": 40, "sleep": 0.1})
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "sitcom_gym.trainers.pipeline", "--config", str(toy.path), "--work-dir",
           str(toy.root), "--quiet"]
    started = time.monotonic()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    state = toy.root / "b.txt.state"
    deadline = time.monotonic() + 60
    while not (state.exists() and int(state.read_text() or 0) >= 3):
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "the toy stage never got going"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    wall_seconds = time.monotonic() - started
    proc.stderr.close()
    # The heartbeat had recorded the time spent, which a kill -9 leaves no chance to write at the end:
    # some of the stage's run, within the pipeline's life.
    assert 0 < json.loads((toy.root / "outputs/pipeline/make_b/record.json").read_text())["elapsed_s"] <= wall_seconds
    child = next(c["pid"] for c in toy.starts() if c["out"] == "b.txt")
    stopped_at = int(state.read_text())
    time.sleep(0.5)  # the stage dies with the pipeline (PR_SET_PDEATHSIG): it makes no further steps
    assert int(state.read_text()) <= stopped_at + 1
    deadline = time.monotonic() + 10
    while Path(f"/proc/{child}").exists() and "zombie" not in Path(f"/proc/{child}/status").read_text():
        assert time.monotonic() < deadline, "the stage outlived the killed pipeline"
        time.sleep(0.05)

    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    starts = toy.starts()
    assert [c["out"] for c in starts] == ["a.txt", "b.txt", "b.txt"]  # make_a was not redone
    assert starts[2]["start"] >= 3  # make_b went on from its saved step
    assert (toy.root / "b.txt").read_text() == "40 steps\n3 steps\nraw data\n"
    assert "make_b" in (toy.root / "outputs/pipeline/make_b/log.txt").read_text()


def test_two_runs_cannot_share_a_work_folder(toy):
    import fcntl

    (toy.root / "outputs/pipeline").mkdir(parents=True)
    with open(toy.root / "outputs/pipeline/lock", "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX)
        with pytest.raises(PipelineError, match="Another pipeline run is using"):
            toy.run()
    assert toy.starts() == []
