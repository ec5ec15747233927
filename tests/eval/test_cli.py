"""sitcom-eval end to end: tables, CSV, JSON, Markdown and videos from a tiny config; resume."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import pytest

from sitcom_gym.eval import cli, runner

TINY = ["--tasks", "PutCarrotOnPlate", "--episodes", "2", "--num-candidates", "2", "--horizon", "2",
        "--policy", "random", "--plots", "false"]


def evaluate(argv):
    return cli.run(cli.parse_args(argv))


def timings_nest(result) -> bool:
    """A planned episode's timings nest: its planning inside each decision, its decisions inside the episode."""
    t = result["timing"]
    return (0 < t["planning_per_decision_s"] <= t["per_decision_s"]
            and t["per_decision_s"] * result["decisions"] <= t["total_s"] * (1 + 1e-9)
            and t["per_action_s"] * result["steps"] == pytest.approx(t["total_s"]))


def _frames(path: Path) -> int:
    cap = cv2.VideoCapture(str(path))
    count = 0
    while cap.read()[0]:
        count += 1
    cap.release()
    return count


def test_cli_end_to_end_writes_table_csv_json_markdown_and_videos(tmp_path, capsys):
    out = tmp_path / "run"
    started = time.perf_counter()
    summary = evaluate([*TINY, "--methods", "sitcom-envsim,expert", "--out", str(out)])
    wall_seconds = time.perf_counter() - started
    printed = capsys.readouterr().out

    episodes = sorted((out / "episodes").rglob("seed_*.json"))
    assert len(episodes) == 4 and summary["pending"] == 0
    results = [json.loads(p.read_text()) for p in episodes]
    for r in results:
        assert r["steps"] == 60 and r["spec"]["seed"] in (100000, 100001)
    planned = [r for r in results if r["spec"]["method"] == "sitcom-envsim"]
    # plan mode with horizon 2 executes 2 real actions per decision
    assert all(r["decisions"] == 30 and timings_nest(r) for r in planned)
    assert sum(r["timing"]["total_s"] for r in results) <= wall_seconds  # the episodes ran one after another
    assert all(r["success"] for r in results if r["spec"]["method"] == "expert")

    # the table on the terminal and in table.txt / results.md
    table = (out / "table.txt").read_text()
    assert "sitcom-envsim n=2 l=2 [random]" in table and "expert" in table and table in printed
    assert "100.0 (100.0)" in table.splitlines()[3]  # expert row
    assert "| method | PutCarrotOnPlate | average |" in (out / "results.md").read_text()

    # CSV rates agree with the per-episode results
    with open(out / "results.csv") as fh:
        rows = list(csv.DictReader(fh))
    row = next(r for r in rows if r["method"] == "sitcom-envsim" and r["task"] == "PutCarrotOnPlate")
    assert int(row["episodes"]) == 2 and row["num_candidates"] == "2" and row["horizon"] == "2"
    assert float(row["success"]) == pytest.approx(sum(r["success"] for r in planned) / 2)
    assert float(row["partial_success"]) == pytest.approx(sum(r["partial_success"] for r in planned) / 2)
    assert json.loads((out / "results.json").read_text())["rows"][0]["label"] == "sitcom-envsim n=2 l=2 [random]"

    # videos: the first episode of each cell; the real one has every real frame (61)
    videos = sorted((out / "videos").rglob("*.mp4"))
    names = [v.name for v in videos]
    assert names == ["expert_seed100000.mp4", "sitcom-envsim__p-random__n2__l2__t1__xplan_seed100000.mp4",
                     "sitcom-envsim__p-random__n2__l2__t1__xplan_seed100000_candidates.mp4"]
    assert _frames(videos[1]) == 61
    # candidates: decisions 0 and 3, each horizon + 1 = 3 frames, panels = real + 2 candidates
    cand = cv2.VideoCapture(str(videos[2]))
    ok, frame = cand.read()
    assert ok and frame.shape[1] == 3 * (64 * 2 + 6)
    assert _frames(videos[2]) == 6


def test_limit_then_rerun_resumes_without_redoing(tmp_path, monkeypatch):
    out = tmp_path / "run"
    argv = [*TINY, "--methods", "expert", "--episodes", "3", "--out", str(out)]
    first = evaluate([*argv, "--limit", "2"])
    assert first["pending"] == 1 and len(first["results"]) == 2
    stored = {p: p.read_bytes() for p in (out / "episodes").rglob("*.json")}

    calls = []
    real = runner.run_episode
    monkeypatch.setattr(runner, "run_episode", lambda spec: calls.append(spec.seed) or real(spec))
    second = evaluate(argv)
    assert calls == [100002]  # only the missing episode ran
    assert second["pending"] == 0 and second["rows"][0]["average"]["episodes"] == 3
    assert all(p.read_bytes() == b for p, b in stored.items())  # finished results untouched


def test_killed_run_resumes_and_leaves_no_partial_files(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "sitcom_gym.eval", *TINY, "--methods", "expert", "--episodes", "4",
           "--videos", "0", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=dict(os.environ))
    deadline = time.time() + 120
    while time.time() < deadline and not list((out / "episodes").rglob("seed_*.json")):
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done_before = sorted(p.name for p in (out / "episodes").rglob("seed_*.json"))
    assert 1 <= len(done_before) < 4, done_before
    for p in (out / "episodes").rglob("*.json"):
        json.loads(p.read_text())  # every stored result is whole

    summary = evaluate([*TINY, "--methods", "expert", "--episodes", "4", "--videos", "0", "--out", str(out)])
    assert summary["pending"] == 0 and len(summary["results"]) == 4
    assert all(r["success"] for r in summary["results"])
    leftovers = [p for p in out.rglob("*") if ".tmp" in p.name]
    assert not leftovers


def test_import_factory_method_runs_greedily(tmp_path):
    summary = evaluate(["--tasks", "put_spoon_on_towel", "--methods", "import:sitcom_gym.envs.expert:ScriptedExpert",
                        "--episodes", "1", "--videos", "0", "--out", str(tmp_path)])
    (row,) = summary["rows"]
    assert row["label"] == "import:sitcom_gym.envs.expert:ScriptedExpert"
    assert row["tasks"]["PutSpoonOnTowel"]["success"] == 1.0


@pytest.mark.parametrize("argv, message", [
    (["--tasks", "PutBananaInBowl"], "Unknown task 'PutBananaInBowl'"),
    (["--methods", "sitcom-magic"], "Unknown method 'sitcom-magic'"),
    (["--methods", "import:nosuchmodule:f"], "Cannot import module 'nosuchmodule'"),
    (["--methods", "missing/policy.pt"], "No policy checkpoint at missing/policy.pt"),
    (["--seed", "42"], "seed 42 is below 90000"),
    (["--seed", "99990", "--episodes", "24"], "seeds 99990..100013 straddle the validation and evaluation"),
    (["--execute", "all"], "execute must be 'plan' or an int >= 1"),
    (["--num-candidates", "0"], "num_candidates must be a non-empty list of ints >= 1"),
    (["--backend", "dask"], "backend must be 'serial' or 'ray'"),
    (["--episodes", "x"], "Config field 'episodes' expects int"),
])
def test_bad_options_exit_with_a_message_naming_the_value(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_world_model_method_with_a_given_checkpoint(tmp_path):
    import torch

    from sitcom_gym.trainers.common import save_checkpoint
    from sitcom_gym.world_model import PatchDynamicsModel, PatchTransformerConfig

    torch.manual_seed(0)
    model = PatchDynamicsModel(PatchTransformerConfig(dim=32, heads=2, encoder_layers=1, decoder_layers=1))
    ckpt = save_checkpoint(tmp_path / "tiny_wm.pt", model.checkpoint_state())
    out = tmp_path / "run"
    summary = evaluate([*TINY, "--methods", "sitcom-wm", "--episodes", "1", "--world-model", str(ckpt),
                        "--video-decisions", "0", "--out", str(out)])
    (result,) = summary["results"]
    assert result["spec"]["world_model"] == str(ckpt) and result["decisions"] == 30
    assert timings_nest(result)
    videos = sorted(p.name for p in (out / "videos").rglob("*.mp4"))
    assert len(videos) == 2 and videos[1].endswith("_candidates.mp4")
    assert _frames(out / "videos" / "PutCarrotOnPlate" / videos[1]) == 3  # one decision, horizon 2 + 1 frames


def test_trajectory_optimisation_methods_sweep_their_own_population(tmp_path):
    out = tmp_path / "run"
    summary = evaluate([*TINY, "--episodes", "1", "--methods", "sitcom-envsim,sitcom-cem,sitcom-mppi",
                        "--population", "2,3", "--out", str(out)])
    cells = sorted((r["spec"]["method"], r["spec"]["num_candidates"]) for r in summary["results"])
    assert cells == [("sitcom-cem", 2), ("sitcom-cem", 3), ("sitcom-envsim", 2), ("sitcom-mppi", 2),
                     ("sitcom-mppi", 3)]
    cem = [r for r in summary["results"] if r["spec"]["method"] == "sitcom-cem"]
    assert all(r["decisions"] == 30 and timings_nest(r) for r in cem)
    labels = {row["label"] for row in summary["rows"]}
    assert "sitcom-cem pop=3 l=2" in labels and "sitcom-envsim n=2 l=2 [random]" in labels
    # an episode is a function of its spec: the same CEM episode again gives the same actions' outcome
    again = evaluate([*TINY, "--episodes", "1", "--methods", "sitcom-cem", "--population", "3",
                      "--out", str(tmp_path / "again")])
    first = next(r for r in cem if r["spec"]["num_candidates"] == 3)
    assert again["results"][0]["partial_success"] == first["partial_success"]
    assert again["results"][0]["final_reward"] == first["final_reward"]


def test_rollout_temperature_reaches_the_policy_guided_cells_only(capsys):
    from sitcom_gym.eval.report import row_label

    specs = cli.episode_specs(cli.parse_args([*TINY, "--episodes", "1", "--methods", "sft,sitcom-envsim,sitcom-cem",
                                              "--rollout-temperature", "0.5"]))
    by_method = {s.method: s for s in specs}
    assert by_method["sitcom-envsim"].rollout_temperature == 0.5
    assert by_method["sitcom-cem"].rollout_temperature is None and by_method["sft"].rollout_temperature is None
    assert "rt0.5" in by_method["sitcom-envsim"].cell_slug()
    assert row_label(by_method["sitcom-envsim"].cell()) == "sitcom-envsim n=2 l=2 [random] rollout T=0.5"
    greedy = cli.episode_specs(cli.parse_args([*TINY, "--episodes", "1", "--methods", "sitcom-envsim"]))[0]
    assert greedy.rollout_temperature is None and "rt" not in greedy.cell_slug()  # as a spec built directly
    # the episode's planner gets it
    from sitcom_gym.eval.methods import METHODS
    from sitcom_gym.registration import widowx_id

    import gymnasium as gym

    env = gym.make(widowx_id("PutCarrotOnPlate"), image_size=64)
    agent = METHODS["sitcom-envsim"].build(by_method["sitcom-envsim"], env)
    assert agent.env.planner.rollout_temperature == 0.5
    agent.env.close()
    with pytest.raises(SystemExit):
        cli.parse_args([*TINY, "--rollout-temperature", "-1"])
    assert "rollout_temperature must be a finite number >= 0, got -1.0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.parse_args([*TINY, "--methods", "sft,sitcom-cem", "--rollout-temperature", "0.5"])
    assert "applies to the policy-guided SITCOM methods, and none of ['sft', 'sitcom-cem']" in capsys.readouterr().err


def test_greedy_candidate_reaches_the_policy_guided_cells_only(capsys):
    from sitcom_gym.eval.methods import METHODS, EpisodeSpec
    from sitcom_gym.eval.report import row_label
    from sitcom_gym.registration import widowx_id

    import gymnasium as gym

    specs = cli.episode_specs(cli.parse_args([*TINY, "--episodes", "1", "--methods", "sft,sitcom-envsim,sitcom-cem",
                                              "--greedy-candidate", "true"]))
    by_method = {s.method: s for s in specs}
    assert by_method["sitcom-envsim"].greedy_candidate is True
    assert by_method["sitcom-cem"].greedy_candidate is None and by_method["sft"].greedy_candidate is None
    assert by_method["sitcom-envsim"].cell_slug().endswith("__greedy")
    assert row_label(by_method["sitcom-envsim"].cell()) == "sitcom-envsim n=2 l=2 [random] +greedy"
    off = EpisodeSpec.from_dict({**by_method["sitcom-envsim"].to_dict(), "greedy_candidate": False})
    assert off.greedy_candidate is None and "greedy" not in off.cell_slug()  # off has one spelling
    env = gym.make(widowx_id("PutCarrotOnPlate"), image_size=64)
    agent = METHODS["sitcom-envsim"].build(by_method["sitcom-envsim"], env)
    assert agent.env.greedy_candidate is True
    agent.env.close()
    with pytest.raises(SystemExit):
        cli.parse_args([*TINY, "--methods", "sft,sitcom-cem", "--greedy-candidate", "true"])
    assert "greedy_candidate True applies to the policy-guided SITCOM methods, and none of ['sft', 'sitcom-cem']" \
        in capsys.readouterr().err


def test_planning_cells_default_to_their_backends_proposal_policy():
    base = ["--tasks", "PutCarrotOnPlate", "--episodes", "1", "--plots", "false",
            "--methods", "sft,sitcom-envsim,sitcom-wm,sitcom-wm-learned,sitcom-envsim-learned"]
    policies = {s.method: s.policy for s in cli.episode_specs(cli.parse_args(base))}
    assert policies == {"sft": None, "sitcom-envsim": "sft", "sitcom-envsim-learned": "sft",
                        "sitcom-wm": "sft-imagination", "sitcom-wm-learned": "sft-imagination"}
    pinned = {s.method: s.policy for s in cli.episode_specs(cli.parse_args([*base, "--policy", "base"]))}
    assert pinned == {"sft": None, **{m: "base" for m in policies if m != "sft"}}
