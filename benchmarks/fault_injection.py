"""Fault injection: kill -9 long runs at random points, restart them, and compare with uninterrupted runs.

Scenarios (each a CLI run in a subprocess, small enough for a 2-core CPU):

* ``collect``   ``python -m sitcom_gym.trainers.collect`` (noisy expert, failures kept);
* ``vla_sft``   ``python -m sitcom_gym.trainers.vla_sft`` (tiny compact VLA on a tiny dataset);
* ``dynamics``  ``python -m sitcom_gym.trainers.dynamics`` (tiny world model, no perceptual loss);
* ``eval``      ``python -m sitcom_gym.eval`` (a small sweep: random policy and SITCOM-EnvSim).

For each run: an uninterrupted reference run; then the same command in a fresh folder,
SIGKILLed after a random delay, up to ``--kills`` times, each restart reusing the folder,
and finally run to completion. After every kill, every file left must be complete and
readable (episodes, checkpoints, JSON; a JSON-lines log may end in one cut line, which
its readers drop). At the end the outputs are compared with the reference: arrays and
weights bit for bit, metrics and tables field by field, leaving out wall-clock fields
(``train_seconds``, ``elapsed_s``, timings). "Items lost" counts reference episodes /
metric records / result rows that are missing or differ.

    python -m benchmarks.fault_injection [--runs 3] [--kills 3] [--scenarios collect vla_sft dynamics eval]
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# Keys whose values are wall-clock measurements: they differ between any two runs.
TIMING_KEYS = {"timing", "train_seconds", "elapsed_s", "planning_time", "execution_time", "time_per_action",
               "seconds", "wall_s", "eval_seconds", "time", "duration_s", "planning_s", "step_time",
               "planning_time_s", "execution_time_s", "episode_seconds", "time_per_action_s"}


def _python() -> list[str]:
    return [sys.executable]


# ---------------------------------------------------------------------- scenarios
def collect_cmd(out: Path, _: Path) -> list[str]:
    return _python() + ["-m", "sitcom_gym.trainers.collect", "--out", str(out),
                        "--tasks", "put_carrot_on_plate,put_spoon_on_towel", "--episodes-per-task", "3",
                        "--max-attempts-per-task", "4", "--noise", "0.3", "--keep-failures", "true",
                        "--image-size", "32", "--seed", "7"]


def vla_cmd(out: Path, data: Path) -> list[str]:
    return _python() + ["-m", "sitcom_gym.trainers.vla_sft", "--data-dirs", str(data), "--out-dir", str(out),
                        "--steps", "60", "--batch-size", "8", "--model.d-model", "32", "--model.depth", "1",
                        "--model.heads", "2", "--model.patch-size", "8", "--eval-every", "0", "--checkpoint-every",
                        "5", "--log-every", "5", "--num-threads", "1", "--seed", "3", "--warmup-steps", "5"]


def dynamics_cmd(out: Path, data: Path) -> list[str]:
    return _python() + ["-m", "sitcom_gym.trainers.dynamics", "--data-dirs", str(data), "--out-dir", str(out),
                        "--steps", "60", "--batch-size", "4", "--arch", "patch_transformer",
                        "--patch_transformer.image-size", "32", "--patch_transformer.dim", "32",
                        "--patch_transformer.heads", "2", "--patch_transformer.encoder-layers", "1",
                        "--patch_transformer.decoder-layers", "1", "--perceptual-weight", "0",
                        "--checkpoint-every", "5", "--log-every", "5", "--holdout-every", "1000",
                        "--num-threads", "1", "--seed", "3", "--warmup-steps", "5"]


def eval_cmd(out: Path, _: Path) -> list[str]:
    return _python() + ["-m", "sitcom_gym.eval", "--tasks", "PutCarrotOnPlate,PutSpoonOnTowel",
                        "--methods", "random,sitcom-envsim", "--policy", "random", "--episodes", "2",
                        "--num-candidates", "2", "--horizon", "2", "--image-size", "32", "--videos", "0",
                        "--plots", "false", "--torch-threads", "1", "--out", str(out)]


SCENARIOS = {"collect": collect_cmd, "vla_sft": vla_cmd, "dynamics": dynamics_cmd, "eval": eval_cmd}


def make_training_data(folder: Path) -> None:
    """Four short expert episodes at 32 px for the training scenarios."""
    subprocess.run(_python() + ["-m", "sitcom_gym.trainers.collect", "--out", str(folder),
                                "--tasks", "put_carrot_on_plate,put_spoon_on_towel", "--episodes-per-task", "2",
                                "--max-attempts-per-task", "4", "--image-size", "32", "--seed", "11"],
                   check=True, capture_output=True, env=_env())


def _env() -> dict:
    return dict(os.environ, SITCOM_NO_PROGRESS="1", RL_LOGGING_LEVEL="WARNING", PYTHONHASHSEED="0")


# ---------------------------------------------------------------------- integrity of what a kill leaves
def check_files(folder: Path) -> tuple[list[str], dict]:
    """Problems with files in ``folder`` (empty when all are complete), and counts of what was seen."""
    from sitcom_gym.data.episodes import read_episode
    from sitcom_gym.trainers.common import load_checkpoint

    problems, seen = [], {"files": 0, "temporary": 0, "cut_log_lines": 0}
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):
        seen["files"] += 1
        name = path.name
        if ".tmp" in name:  # an atomic writer's temporary file: readers skip it
            seen["temporary"] += 1
            continue
        try:
            if name.endswith(".hdf5"):
                read_episode(path)
            elif name.endswith(".pt"):
                load_checkpoint(path)
            elif name.endswith(".jsonl"):
                lines = path.read_text().split("\n")
                complete, last = lines[:-1], lines[-1]
                for line in complete:
                    if line.strip():
                        json.loads(line)
                if last.strip():  # no newline yet: cut by the kill (readers drop it)
                    seen["cut_log_lines"] += 1
            elif name.endswith(".json"):
                json.loads(path.read_text())
            elif name.endswith((".yaml", ".yml")):
                import yaml

                yaml.safe_load(path.read_text())
            elif name.endswith(".csv"):
                list(csv.reader(path.read_text().splitlines()))
        except Exception as err:  # noqa: BLE001
            problems.append(f"{path.relative_to(folder)}: {type(err).__name__}: {str(err)[:200]}")
    return problems, seen


# ---------------------------------------------------------------------- comparing outputs
# Config fields naming the run's own folder: the interrupted runs live in other folders.
FOLDER_KEYS = {"out", "out_dir", "store"}


def _strip(value):
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items()
                if k not in TIMING_KEYS and k not in FOLDER_KEYS and not k.endswith(("_time", "_s"))}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def _jsonl(path: Path) -> list[dict]:
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def compare_collect(ref: Path, run: Path) -> tuple[int, int, list[str]]:
    from sitcom_gym.data.episodes import read_episode

    diffs, ref_files = [], sorted(p.name for p in ref.glob("episode_*.hdf5"))
    lost = 0
    for name in ref_files:
        if not (run / name).is_file():
            lost += 1
            diffs.append(f"missing {name}")
            continue
        a, b = read_episode(ref / name), read_episode(run / name)
        same = (all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("images", "states", "actions", "rewards"))
                and a.meta == b.meta and a.instruction == b.instruction
                and all(np.array_equal(a.flags[k], b.flags[k]) for k in a.flags)
                and all(np.array_equal(a.reward_terms[k], b.reward_terms[k]) for k in a.reward_terms))
        if not same:
            lost += 1
            diffs.append(f"{name} differs")
    extra = sorted(set(p.name for p in run.glob("episode_*.hdf5")) - set(ref_files))
    diffs += [f"extra {n}" for n in extra]
    attempts = lambda d: sorted(json.dumps(r, sort_keys=True) for r in _jsonl(d / "attempts.jsonl"))  # noqa: E731
    if attempts(ref) != attempts(run):
        diffs.append("attempts.jsonl records differ")
    if json.loads((ref / "summary.json").read_text()) != json.loads((run / "summary.json").read_text()):
        diffs.append("summary.json differs")
    return len(ref_files), lost, diffs


def _weights(path: Path, key_path: tuple[str, ...]) -> dict:
    from sitcom_gym.trainers.common import load_checkpoint

    state = load_checkpoint(path)
    for key in key_path:
        state = state[key]
    return state


def _compare_weights(a: dict, b: dict) -> list[str]:
    import torch

    if a.keys() != b.keys():
        return ["weight names differ"]
    worst = max(float((a[k].float() - b[k].float()).abs().max()) if a[k].numel() else 0.0 for k in a)
    bad = [k for k in a if not torch.equal(a[k], b[k])]
    return [f"{len(bad)} of {len(a)} weight tensors differ (max |diff| {worst:.3g}), e.g. {bad[:3]}"] if bad else []


def _compare_metrics(ref: Path, run: Path) -> tuple[int, int, list[str]]:
    a = [_strip(r) for r in _jsonl(ref)]
    b = [_strip(r) for r in _jsonl(run)]
    by_key = lambda rows: {json.dumps({k: r.get(k) for k in ("step", "event")}): r for r in rows}  # noqa: E731
    ra, rb = by_key(a), by_key(b)
    lost = sum(1 for k, r in ra.items() if rb.get(k) != r)
    diffs = []
    for k, r in ra.items():
        if rb.get(k) != r:
            other = rb.get(k)
            changed = sorted(f for f in r if other is None or other.get(f) != r[f]) if other else ["missing"]
            diffs.append(f"metrics record {k} differs in {changed}")
    return len(ra), lost, diffs[:5] + ([f"... {len(diffs) - 5} more"] if len(diffs) > 5 else [])


def compare_vla(ref: Path, run: Path) -> tuple[int, int, list[str]]:
    items, lost, diffs = _compare_metrics(ref / "metrics.jsonl", run / "metrics.jsonl")
    a, b = (_strip(json.loads((d / "summary.json").read_text())) for d in (ref, run))
    if a != b:
        diffs.append(f"summary.json differs in {sorted(k for k in a if a.get(k) != b.get(k))}")
    weight_diffs = _compare_weights(_weights(ref / "policy.pt", ("model",)), _weights(run / "policy.pt", ("model",)))
    return items + 1, lost + bool(weight_diffs), diffs + weight_diffs


def compare_dynamics(ref: Path, run: Path) -> tuple[int, int, list[str]]:
    items, lost, diffs = _compare_metrics(ref / "metrics.jsonl", run / "metrics.jsonl")
    weight_diffs = _compare_weights(_weights(ref / "model.pt", ("model",)), _weights(run / "model.pt", ("model",)))
    return items + 1, lost + bool(weight_diffs), diffs + weight_diffs


def compare_eval(ref: Path, run: Path) -> tuple[int, int, list[str]]:
    ref_eps = sorted(p.relative_to(ref) for p in (ref / "episodes").rglob("*.json"))
    lost, diffs = 0, []
    for rel in ref_eps:
        if not (run / rel).is_file():
            lost += 1
            diffs.append(f"missing {rel}")
            continue
        a, b = _strip(json.loads((ref / rel).read_text())), _strip(json.loads((run / rel).read_text()))
        if a != b:
            lost += 1
            diffs.append(f"{rel} differs in {sorted(k for k in a if a.get(k) != b.get(k))}")
    table = [p for p in ("results.json",) if (ref / p).is_file()]
    for name in table:
        if _strip(json.loads((ref / name).read_text())) != _strip(json.loads((run / name).read_text())):
            diffs.append(f"{name} differs")
    return len(ref_eps), lost, diffs


COMPARE = {"collect": compare_collect, "vla_sft": compare_vla, "dynamics": compare_dynamics, "eval": compare_eval}


# ---------------------------------------------------------------------- the kill loop
def run_to_end(cmd: list[str], log) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=_env())
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {proc.returncode}")
    return time.perf_counter() - t0


def interrupted_run(cmd: list[str], out: Path, kills: int, duration: float, rng, log) -> dict:
    """Kills ``cmd`` up to ``kills`` times at random moments, checking the files after each; then finishes it."""
    injected, problems, seen_tmp, cut_lines = 0, [], 0, 0
    for attempt in range(kills):
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=_env())
        # A restarted run has less left to do: later kills come sooner, so they still land mid-run.
        delay = float(rng.uniform(0.25, 0.9) * duration * 0.7**attempt)
        try:
            proc.wait(timeout=delay)
            break  # finished before the kill: nothing left to interrupt
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            injected += 1
        bad, seen = check_files(out) if out.exists() else ([], {"temporary": 0, "cut_log_lines": 0})
        problems += [f"after kill {injected} at {delay:.1f}s: {p}" for p in bad]
        seen_tmp = max(seen_tmp, seen["temporary"])
        cut_lines += seen["cut_log_lines"]
    finished = True
    try:
        run_to_end(cmd, log)
    except RuntimeError as err:
        finished = False
        problems.append(f"did not finish after the kills: {err}")
    bad, seen = check_files(out)
    problems += [f"at the end: {p}" for p in bad]
    return {"kills": injected, "finished": finished, "problems": problems, "temporary_files_seen": seen_tmp,
            "temporary_files_left": seen["temporary"], "cut_log_lines": cut_lines}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="*", default=list(SCENARIOS), choices=list(SCENARIOS))
    parser.add_argument("--runs", type=int, default=3, help="interrupted runs per scenario")
    parser.add_argument("--kills", type=int, default=3, help="kills per interrupted run (at most)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--keep", help="keep the run folders here (default: a temporary folder)")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    root = Path(args.keep or tempfile.mkdtemp(prefix="fault_injection_"))
    root.mkdir(parents=True, exist_ok=True)
    log = open(root / "runs.log", "ab")
    data = root / "train_data"
    if any(s in args.scenarios for s in ("vla_sft", "dynamics")) and not data.exists():
        make_training_data(data)

    print(f"kill -9 fault injection: {args.runs} interrupted run(s) per scenario, up to {args.kills} kills each")
    print(f"{'scenario':10s} {'kills':>6s} {'recovered':>10s} {'items':>6s} {'lost':>5s} {'bad files':>9s} "
          f"{'tmp left':>8s} {'ref time':>8s}")
    totals = {"kills": 0, "runs": 0, "recovered": 0, "items": 0, "lost": 0}
    for name in args.scenarios:
        make_cmd = SCENARIOS[name]
        ref = root / name / "reference"
        shutil.rmtree(ref, ignore_errors=True)
        duration = run_to_end(make_cmd(ref, data), log)
        kills = recovered = items = lost = bad = tmp_left = 0
        notes = []
        for i in range(args.runs):
            out = root / name / f"interrupted_{i}"
            shutil.rmtree(out, ignore_errors=True)
            res = interrupted_run(make_cmd(out, data), out, args.kills, duration, rng, log)
            n_items, n_lost, diffs = COMPARE[name](ref, out) if res["finished"] else (0, 0, ["not finished"])
            ok = res["finished"] and not res["problems"] and not n_lost and not diffs
            kills += res["kills"]
            recovered += ok
            items += n_items
            lost += n_lost
            bad += len(res["problems"])
            tmp_left += res["temporary_files_left"]
            notes += [f"run {i}: {p}" for p in res["problems"] + diffs]
        totals["kills"] += kills
        totals["runs"] += args.runs
        totals["recovered"] += recovered
        totals["items"] += items
        totals["lost"] += lost
        print(f"{name:10s} {kills:6d} {recovered:5d}/{args.runs:<4d} {items:6d} {lost:5d} {bad:9d} {tmp_left:8d} "
              f"{duration:7.1f}s", flush=True)
        for note in notes[:8]:
            print(f"    {note}")
    print(f"total: {totals['kills']} kills injected, {totals['recovered']}/{totals['runs']} runs recovered "
          f"identically, {totals['lost']} of {totals['items']} items lost or different")
    print(f"(run folders and logs in {root})")
    return 0 if totals["lost"] == 0 and totals["recovered"] == totals["runs"] else 1


if __name__ == "__main__":
    sys.exit(main())
