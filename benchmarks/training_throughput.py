"""Training samples/s of the dynamics and VLA SFT trainers with 1 and 2 data-parallel processes.

The measurement, on an otherwise idle machine (both trainers, 1 process x 2 threads against 2
torchrun processes x 1 thread on a 2-core host)::

    python -m benchmarks.training_throughput

Other runs::

    python -m benchmarks.training_throughput --trainers dynamics --steps 10          # dynamics only, shorter
    python -m benchmarks.training_throughput --device cuda --precision bf16 --threads 8   # nccl between GPUs
    python -m benchmarks.training_throughput --trainers dynamics --processes 1 --device cuda --precision bf16 \\
        --dynamics-config configs/dynamics_gpu.yaml --data outputs/data/wm_expert_noisy --unroll 10 \\
        --batch-size 32 --set dynamics.policy_loss_policy=sitcom_gym/checkpoints/vla_sft_imagination.pt  # another recipe's step

Each trainer runs once per process count, launched by torchrun
(:func:`sitcom_gym.trainers.distributed.launch`; gloo between CPU processes, nccl between GPUs),
for ``--warmup`` untimed steps and then ``--steps`` timed ones, all of the same global batch
(``--batch-size``, split evenly over the processes). The seconds are the trainer's own clock in
its ``metrics.jsonl``, logged at every step (dynamics: ``elapsed_s``, the wall clock of the
training loop; VLA SFT: ``train_seconds``, the time inside its step function), from the end of
the last warm-up step to the end of the last timed step; start-up, data loading and the final
save are outside it. samples/s = global batch x timed steps / seconds (a dynamics sample is one
``--unroll``-step window, a VLA sample one frame); the last column is its ratio to 1 process.
Beside them, the median (min) of the timed steps' times: the typical step and the least
disturbed one (the VLA trainer's clock counts hundredths of a second).

Threads: ``--threads`` (default: the cores this process may use) is split evenly over each run's
processes (torch threads and ``OMP_NUM_THREADS`` of each), so every run uses the same cores.

Recipes: each trainer's settings are its recipe's (``--dynamics-config``, default
configs/dynamics_conv.yaml; ``--vla-config``, default configs/vla_base.yaml), except what the
benchmark sets: the data, the run folder, the schedule (one phase of ``--unroll`` x
``--batch-size`` for ``--warmup`` + ``--steps`` steps), logging at every step, no checkpoint before
the end, no evaluation, no export, no proprio fit, and no VLA object head (its positions come
from replaying real episodes). ``--set TRAINER.FIELD=VALUE`` (YAML value) changes any other field.

Data: ``--episodes`` synthetic episodes (random frames, states and actions of ``EPISODE_STEPS``
steps, the recipe's frame size) written into the work folder, or with ``--data`` that many
episodes per folder (dynamics) and per task (VLA) of a folder of real ones. The arithmetic of a
step does not depend on the frames; the arm painter of a world model with ``arm_input`` renders
the arm at the data's states, so time such a recipe on real episodes.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.timing import MIN_REPEATS, median_min

REPO = Path(__file__).resolve().parents[1]
EPISODE_STEPS = 20  # steps of a synthetic episode


@dataclasses.dataclass(frozen=True)
class TrainerSpec:
    """How the benchmark runs one trainer: its module, config class, recipe and clock."""

    name: str
    module: str  # the python -m target
    config_class: str  # "module:Class"
    recipe: Path  # the default config file of its settings
    clock: str  # the metrics.jsonl field of seconds trained so far
    sample: str  # what one row of a batch is, for the printout

    def config_cls(self):
        import importlib

        module, _, name = self.config_class.partition(":")
        return getattr(importlib.import_module(module), name)


TRAINERS = {
    "dynamics": TrainerSpec("dynamics", "sitcom_gym.trainers.dynamics",
                            "sitcom_gym.trainers.dynamics:DynamicsTrainConfig", REPO / "configs/dynamics_conv.yaml",
                            "elapsed_s", "one UNROLL-step window"),
    "vla_sft": TrainerSpec("vla_sft", "sitcom_gym.trainers.vla_sft", "sitcom_gym.trainers.vla_sft:VLASFTConfig",
                           REPO / "configs/vla_base.yaml", "train_seconds", "one frame"),
}


# ---------------------------------------------------------------------- arguments
def _int_list(text: str, name: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SystemExit(f"--{name} must be comma-separated integers, got {text!r}.") from None
    if not values or min(values) < 1 or len(set(values)) != len(values):
        raise SystemExit(f"--{name} must list distinct integers >= 1, got {text!r}.")
    return values


def _overrides(items: list[str]) -> dict[str, dict]:
    """``--set TRAINER.FIELD=VALUE`` items -> {trainer: {field: value}} (values read as YAML; dotted
    fields go into nested sections: ``dynamics.conv_film.channels=96``)."""
    import yaml

    out: dict[str, dict] = {name: {} for name in TRAINERS}
    for item in items:
        key, sep, text = item.partition("=")
        trainer, _, field = key.partition(".")
        if not sep or trainer not in TRAINERS or not field:
            raise SystemExit(f"--set takes TRAINER.FIELD=VALUE with TRAINER one of {sorted(TRAINERS)}, got {item!r}.")
        target = out[trainer]
        *outer, last = field.split(".")
        for part in outer:
            target = target.setdefault(part, {})
        target[last] = yaml.safe_load(text)
    return out


def _merge(base: dict, changes: dict) -> dict:
    merged = dict(base)
    for key, value in changes.items():
        merged[key] = _merge(merged[key], value) if isinstance(value, dict) and isinstance(merged.get(key), dict) \
            else value
    return merged


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--trainers", default="dynamics,vla_sft", help=f"comma-separated, of {sorted(TRAINERS)}")
    parser.add_argument("--processes", default="1,2", help="process counts to run, comma-separated; must include 1")
    parser.add_argument("--threads", type=int, default=len(os.sched_getaffinity(0)),
                        help="CPU threads of each run, split evenly over its processes (default: the usable cores)")
    parser.add_argument("--batch-size", type=int, default=16, help="global batch (every process count divides it)")
    parser.add_argument("--unroll", type=int, default=3, help="dynamics: steps each window unrolls")
    parser.add_argument("--warmup", type=int, default=5, help="untimed steps before the clock starts")
    parser.add_argument("--steps", type=int, default=20, help="timed steps")
    parser.add_argument("--device", default="cpu", help="cpu, cuda (each process its own GPU), auto or mps (1 process)")
    parser.add_argument("--precision", default="fp32", help="fp32 or bf16")
    parser.add_argument("--data", default="", help="a folder of real episodes (default: synthetic ones)")
    parser.add_argument("--episodes", type=int, default=12, help="synthetic episodes, or episodes used from --data")
    parser.add_argument("--dynamics-config", default=str(TRAINERS["dynamics"].recipe), help="dynamics recipe YAML")
    parser.add_argument("--vla-config", default=str(TRAINERS["vla_sft"].recipe), help="VLA SFT recipe YAML")
    parser.add_argument("--set", action="append", default=[], metavar="TRAINER.FIELD=VALUE",
                        help="change a field of a trainer's config (repeatable)")
    parser.add_argument("--work-dir", default="", help="keep data and runs here (default: a temporary folder)")
    parser.add_argument("--timeout", type=float, default=1200, help="seconds one launch may take")
    args = parser.parse_args(argv)
    args.trainers = [t for t in args.trainers.split(",") if t]
    unknown = [t for t in args.trainers if t not in TRAINERS]
    if unknown or not args.trainers:
        raise SystemExit(f"--trainers must name some of {sorted(TRAINERS)}, got {unknown or args.trainers}.")
    args.processes = sorted(_int_list(args.processes, "processes"))
    if args.processes[0] != 1:
        raise SystemExit(f"--processes must include 1 (the baseline of the scaling ratio), got {args.processes}.")
    if args.steps < MIN_REPEATS:
        raise SystemExit(f"--steps must be >= {MIN_REPEATS} (the median and min step need several), got {args.steps}.")
    for name in ("threads", "batch_size", "unroll", "episodes"):
        if getattr(args, name) < 1:
            raise SystemExit(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}.")
    if args.warmup < 0:
        raise SystemExit(f"--warmup must be >= 0, got {args.warmup}.")
    for p in args.processes:
        if args.threads % p or args.batch_size % p:
            raise SystemExit(f"--threads {args.threads} and --batch-size {args.batch_size} must split evenly over "
                             f"{p} processes.")
    if args.unroll >= EPISODE_STEPS and not args.data:
        raise SystemExit(f"--unroll {args.unroll} needs episodes longer than the synthetic ones ({EPISODE_STEPS} "
                         f"steps); give --data.")
    args.overrides = _overrides(args.set)
    return args


def check_device(name: str, precision: str, most_processes: int):
    """The device of a 1-process run; refuses what a run with ``most_processes`` processes cannot use."""
    import torch

    from sitcom_gym.devices import check_precision, resolve_device

    try:
        device = resolve_device(name)
        check_precision(precision, device)
    except ValueError as err:
        raise SystemExit(str(err)) from None
    if most_processes > 1:
        if device.type not in ("cpu", "cuda") or name.startswith("cuda:"):
            raise SystemExit(f"--device {name!r}: several processes run on the CPU (gloo) or on one CUDA device "
                             f"each (give 'cuda'), not on {str(device)!r}.")
        if device.type == "cuda" and torch.cuda.device_count() < most_processes:
            raise SystemExit(f"--processes up to {most_processes} needs as many CUDA devices; this machine has "
                             f"{torch.cuda.device_count()}.")
    return device


# ---------------------------------------------------------------------- data and configs
def write_synthetic_episodes(folder: Path, count: int, image_size: int, seed: int = 0) -> Path:
    """``count`` episodes of random frames, states and actions (training seeds, tasks in turn)."""
    from sitcom_gym.catalog import ACTION_DIM, STATE_DIM, TASK_MODULES
    from sitcom_gym.data.episodes import Episode, episode_path, write_episode

    rng = np.random.default_rng(seed)
    t = EPISODE_STEPS
    for i in range(count):
        task = TASK_MODULES[i % len(TASK_MODULES)]
        actions = rng.uniform(-0.05, 0.05, (t, ACTION_DIM)).astype(np.float32)
        actions[:, -1] = rng.choice([-1.0, 1.0], t)  # the gripper command
        write_episode(episode_path(folder, i), Episode(
            images=rng.integers(0, 256, (t + 1, image_size, image_size, 3), dtype=np.uint8),
            states=rng.normal(0, 0.1, (t + 1, STATE_DIM)).astype(np.float32), actions=actions,
            rewards=np.zeros(t, np.float32), reward_terms={"dense": np.zeros(t, np.float32)},
            flags={"is_success": np.zeros(t, bool), "partial_success": np.zeros(t, bool)},
            instruction=task.replace("_", " "), meta={"task": task, "domain": "sim", "seed": i, "success": False}))
    return folder


def benchmark_values(spec: TrainerSpec, args, data: Path, processes: int) -> dict:
    """The fields the benchmark sets in ``spec``'s config for a run of ``processes`` processes."""
    total = args.warmup + args.steps
    run = {"data_dirs": [str(data)], "resume": False, "log_every": 1, "checkpoint_every": total + 1,
           "num_threads": args.threads // processes, "device": args.device, "precision": args.precision}
    if spec.name == "dynamics":
        return {**run, "curriculum": [f"{args.unroll}:{args.batch_size}:{total}"], "steps": total, "max_minutes": 0.0,
                "max_episodes": args.episodes if args.data else 0, "proprio_steps": 0}
    return {**run, "steps": total, "batch_size": args.batch_size, "episodes_per_task": args.episodes if args.data else 0,
            "eval_every": 0, "final_eval_episodes": 0, "export_path": "", "init_from": "", "object_loss_weight": 0.0,
            "object_data_dirs": [], "object_pretrain_steps": 0}


def make_run_config(spec: TrainerSpec, args, recipe: dict, data: Path, out_dir: Path, processes: int):
    """``spec``'s validated config: the recipe, then ``--set``, then the benchmark's fields."""
    from sitcom_gym.config import make_config

    values = _merge(_merge(recipe, args.overrides[spec.name]), benchmark_values(spec, args, data, processes))
    try:
        return make_config(spec.config_cls(), {**values, "out_dir": str(out_dir)})
    except (ValueError, TypeError) as err:
        raise SystemExit(f"{spec.name} config: {err}") from None


def _recipe(args, spec: TrainerSpec) -> dict:
    from sitcom_gym.config import load_yaml

    path = args.dynamics_config if spec.name == "dynamics" else args.vla_config
    try:
        return load_yaml(path)
    except (ValueError, FileNotFoundError) as err:
        raise SystemExit(f"--{'dynamics' if spec.name == 'dynamics' else 'vla'}-config: {err}") from None


# ---------------------------------------------------------------------- one run
def step_seconds(metrics_path: Path, clock: str, warmup: int, steps: int) -> list[float]:
    """Seconds of each of the ``steps`` steps after step ``warmup``, by the trainer's ``clock`` (its
    running total at every logged step; 0 at step 0).

    Raises:
        SystemExit: the log lacks one of those steps (the run stopped early, or logs less often).
    """
    at = {row["step"]: float(row[clock]) for row in map(json.loads, metrics_path.read_text().splitlines())
          if clock in row and "event" not in row}
    at.setdefault(0, 0.0)
    missing = [s for s in range(warmup, warmup + steps + 1) if s not in at]
    if missing:
        raise SystemExit(f"{metrics_path} has no {clock!r} at step(s) {missing}; logged steps: {sorted(at)}.")
    return [at[s + 1] - at[s] for s in range(warmup, warmup + steps)]


def run_once(spec: TrainerSpec, cfg, processes: int, args, run_dir: Path) -> dict:
    """Launches one run of ``cfg`` as ``processes`` torchrun processes; returns its row of the table."""
    import yaml

    from sitcom_gym.config import config_dict
    from sitcom_gym.trainers.distributed import launch

    run_dir.mkdir(parents=True, exist_ok=True)
    config_path = run_dir / "config.yaml"
    config_path.write_text(yaml.safe_dump(config_dict(cfg), sort_keys=False))
    done = launch(["-m", spec.module], ["--config", str(config_path)], processes=processes,
                  threads_per_process=cfg.num_threads, timeout=args.timeout)
    (run_dir / "log.txt").write_text(done.stdout + done.stderr)
    if done.returncode != 0:
        raise SystemExit(f"{spec.name} with {processes} process(es) failed (exit {done.returncode}); the end of its "
                         f"output ({run_dir / 'log.txt'}):\n{(done.stdout + done.stderr)[-3000:]}")
    per_step = step_seconds(Path(cfg.out_dir) / "metrics.jsonl", spec.clock, args.warmup, args.steps)
    seconds = sum(per_step)
    if not seconds > 0:
        raise SystemExit(f"{spec.name} with {processes} process(es): the timed steps took {seconds} s by its clock.")
    return {"trainer": spec.name, "processes": processes, "threads": cfg.num_threads, "batch": args.batch_size,
            "steps": args.steps, "seconds": seconds, "step_median_min": median_min(per_step),
            "samples_per_s": args.batch_size * args.steps / seconds, "parameters": _parameters(spec, Path(cfg.out_dir))}


def _parameters(spec: TrainerSpec, out_dir: Path):
    if spec.name == "dynamics":
        start = json.loads((out_dir / "metrics.jsonl").read_text().splitlines()[0])
        return start.get("parameters")
    summary = out_dir / "summary.json"
    return json.loads(summary.read_text()).get("parameters") if summary.exists() else None


# ---------------------------------------------------------------------- the table
def print_table(rows: list[dict]) -> None:
    print("| trainer | processes | threads / process | global batch | timed steps | seconds | ms / step, median (min) "
          "| samples/s | vs 1 process |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    base = {r["trainer"]: r["samples_per_s"] for r in rows if r["processes"] == 1}
    for r in rows:
        r["ratio"] = r["samples_per_s"] / base[r["trainer"]]
        print(f"| {r['trainer']} | {r['processes']} | {r['threads']} | {r['batch']} | {r['steps']} | "
              f"{r['seconds']:.2f} | {1e3 * r['step_median_min'][0]:.0f} ({1e3 * r['step_median_min'][1]:.0f}) | "
              f"{r['samples_per_s']:.1f} | {r['ratio']:.2f} |")


def describe(spec: TrainerSpec, cfg, args, parameters) -> str:
    """One line on what a trainer's runs trained."""
    recipe = Path(args.dynamics_config if spec.name == "dynamics" else args.vla_config).resolve()
    recipe = recipe.relative_to(REPO) if recipe.is_relative_to(REPO) else recipe
    if spec.name == "dynamics":
        size = cfg.architecture.image_size
        what = f"{cfg.arch} world model, {size}x{size} frames"
    else:
        what = f"compact VLA, d_model {cfg.model.d_model}, depth {cfg.model.depth}"
    params = f", {parameters / 1e6:.2f} M parameters" if parameters else ""
    return f"{spec.name}: {what}{params} (recipe {recipe}); a sample is {spec.sample.replace('UNROLL', str(args.unroll))}"


def main(argv=None) -> list[dict]:
    """Runs the benchmark and prints its table; returns the rows (with the scaling ratio ``ratio``)."""
    args = parse_args(argv)
    device = check_device(args.device, args.precision, max(args.processes))
    specs = [TRAINERS[t] for t in args.trainers]
    recipes = {spec.name: _recipe(args, spec) for spec in specs}
    with tempfile.TemporaryDirectory(prefix="training_throughput_") as scratch:
        work = Path(args.work_dir or scratch)
        data = Path(args.data) if args.data else work / "data"
        # every config is checked before anything runs
        configs = {spec.name: {p: make_run_config(spec, args, recipes[spec.name], data, work / f"{spec.name}_{p}proc", p)
                               for p in args.processes} for spec in specs}
        image_size = configs["dynamics"][1].architecture.image_size if "dynamics" in configs else 64
        if args.data:
            _check_data(data, image_size if "dynamics" in configs else None)
            described = f"up to {args.episodes} episodes (dynamics: per folder, VLA: per task) of {data}"
        else:
            write_synthetic_episodes(data, args.episodes, image_size)
            described = f"{args.episodes} synthetic episodes of {EPISODE_STEPS} steps, {image_size}x{image_size} frames"
        import torch

        load_before = os.getloadavg()[0]
        busy = " (other work is running: these timings do not measure this machine)" if load_before >= 0.5 else ""
        print(f"host: {platform.processor() or platform.machine()}, {len(os.sched_getaffinity(0))} usable cores, load "
              f"average {load_before:.2f} before the runs{busy}; torch {torch.__version__}")
        print(f"device: {device.type} ({'nccl' if device.type == 'cuda' else 'gloo'} between processes), precision "
              f"{args.precision}")
        print("threads: " + ", ".join(f"{p} process{'es' if p > 1 else ''} x {args.threads // p} "
                                      f"thread{'s' if args.threads // p > 1 else ''}" for p in args.processes)
              + f" ({args.threads} per run; the torch threads and OMP_NUM_THREADS of each process)")
        print(f"data: {described}")
        print(f"timed: {args.steps} steps after {args.warmup} warm-up step(s), global batch {args.batch_size}, by each "
              f"trainer's own clock in its metrics.jsonl")
        rows = []
        for spec in specs:
            runs = [run_once(spec, configs[spec.name][p], p, args, work / f"{spec.name}_{p}proc") for p in args.processes]
            print(describe(spec, configs[spec.name][1], args, runs[0]["parameters"]))
            rows += runs
        print(f"load average {os.getloadavg()[0]:.2f} after the runs")
        print_table(rows)
    return rows


def _check_data(folder: Path, image_size: int | None) -> None:
    from sitcom_gym.data.episodes import list_episodes, read_episode

    try:
        files = list_episodes(folder)
    except FileNotFoundError as err:
        raise SystemExit(f"--data: {err}") from None
    if not files:
        raise SystemExit(f"--data {folder} holds no episode files.")
    size = read_episode(files[0]).images.shape[1:3]
    if image_size is not None and tuple(size) != (image_size, image_size):
        raise SystemExit(f"--data {folder} has {size[0]}x{size[1]} frames; the dynamics recipe takes "
                         f"{image_size}x{image_size}.")


if __name__ == "__main__":
    main()
