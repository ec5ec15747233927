"""``sitcom-eval``: tasks x methods x (n, horizon) x seeds -> success tables, CSV/JSON/Markdown, plots, videos.

    sitcom-eval --tasks PutCarrotOnPlate --methods sft,sitcom-envsim,sitcom-wm --episodes 4
    sitcom-eval --config configs/eval_table1.yaml --backend ray          # local Ray
    sitcom-eval --config configs/eval_breadth.yaml --backend ray --address auto   # a running cluster

Rerunning with the same ``--out`` resumes: finished episodes are read back, not redone.
"""

from __future__ import annotations

import dataclasses
import itertools
import sys
import time
from pathlib import Path

from sitcom_gym.catalog import EVALUATION_SEED_START, VALIDATION_SEED_START, seed_split
from sitcom_gym.policies.protocol import check_temperature
from sitcom_gym.registration import WIDOWX_TASKS

from .methods import (DOMAINS, METHODS, TRAJOPT_METHODS, EpisodeSpec, check_method, default_proposal_policy,
                      method_plans, rolls_out_policy, task_suffix)

_METHOD_HELP = "; ".join(f"{name}: {m.help}" for name, m in METHODS.items())


@dataclasses.dataclass
class EvalConfig:
    """Evaluate policies and SITCOM on the WidowX tasks (success, partial success, time per action)."""

    tasks: list[str] = dataclasses.field(default_factory=lambda: list(WIDOWX_TASKS),
                                         metadata={"help": "comma-separated tasks (id suffix, gym id or module)"})
    methods: list[str] = dataclasses.field(
        default_factory=lambda: ["sft", "sitcom-envsim", "sitcom-wm"],
        metadata={"help": f"comma-separated methods: {_METHOD_HELP}; or import:module:factory (factory(env) -> "
                          f"policy, run greedily) or a VLA checkpoint path"})
    episodes: int = dataclasses.field(default=24, metadata={"help": "episodes per task (SimplerEnv uses 24)"})
    seed: int = dataclasses.field(default=EVALUATION_SEED_START, metadata={
        "help": f"first seed; episode i uses seed + i. Evaluation seeds (>= {EVALUATION_SEED_START}) for reported "
                f"tables, validation seeds ({VALIDATION_SEED_START}-{EVALUATION_SEED_START - 1}) for choosing "
                f"settings; training seeds (< {VALIDATION_SEED_START}) are refused"})
    policy: str = dataclasses.field(default="", metadata={
        "help": "proposal policy of the SITCOM methods: base, sft, sft-imagination, random, import:module:factory or "
                "a checkpoint (empty: each backend's default, sft for EnvSim and sft-imagination for the world model)"})
    num_candidates: list[int] = dataclasses.field(default_factory=lambda: [5], metadata={
        "help": "n, candidates per decision (comma-separated values sweep)"})
    population: list[int] = dataclasses.field(default_factory=list, metadata={
        "help": f"sequences per iteration of {', '.join(TRAJOPT_METHODS)} (comma-separated values sweep; empty: "
                f"num_candidates), e.g. to match their planning time to the policy-guided methods'"})
    horizon: list[int] = dataclasses.field(default_factory=lambda: [10], metadata={
        "help": "l, rollout length (comma-separated values sweep)"})
    temperature: float = dataclasses.field(default=1.0, metadata={"help": "sampling temperature of first actions"})
    rollout_temperature: float = dataclasses.field(default=0.0, metadata={
        "help": "sampling temperature of the policy-guided methods' actions after each rollout's first one (0: "
                "greedy, the paper's Algorithm 1)"})
    greedy_candidate: bool = dataclasses.field(default=False, metadata={
        "help": "make the policy's greedy action one of the policy-guided methods' n first actions (the others "
                "sampled at --temperature)"})
    execute: str = dataclasses.field(default="plan", metadata={
        "help": "'plan' (execute the whole chosen sequence) or k (its first k actions, then replan)"})
    domain: str = dataclasses.field(default="sim", metadata={"help": f"env domain: {', '.join(DOMAINS)}"})
    image_size: int = dataclasses.field(default=64, metadata={"help": "camera resolution (the shipped models use 64)"})
    world_model: str = dataclasses.field(default="", metadata={
        "help": "world-model checkpoint for sitcom-wm* (empty: the shipped one)"})
    out: str = dataclasses.field(default="outputs/eval/default", metadata={
        "help": "output folder (tables, plots; also episodes and videos unless --store is set); reusing it resumes"})
    store: str = dataclasses.field(default="", metadata={
        "help": "folder of per-episode results and videos, shareable between configs (empty: --out)"})
    videos: int = dataclasses.field(default=1, metadata={
        "help": "episodes per task and method that get an mp4 (the first ones); 0: none"})
    video_decisions: list[int] = dataclasses.field(default_factory=lambda: [0, 3], metadata={
        "help": "planning decisions whose n candidate rollouts go into the *_candidates.mp4"})
    backend: str = dataclasses.field(default="serial", metadata={"help": "serial or ray"})
    address: str = dataclasses.field(default="", metadata={
        "help": "Ray cluster address to join (empty: start a local Ray instance)"})
    num_cpus: int = dataclasses.field(default=0, metadata={"help": "CPUs of the local Ray instance (0: all)"})
    device: str = dataclasses.field(default="cpu", metadata={
        "help": "where the policy, world model and learned reward run: cpu, cuda, cuda:N, mps or auto (auto "
                "resolves here to this machine's device). A device other than cpu is part of each episode's cell"})
    num_gpus: float = dataclasses.field(default=0.0, metadata={
        "help": "GPUs each Ray task asks for (--backend ray; a fraction shares a GPU; needed for a GPU --device)"})
    torch_threads: int = dataclasses.field(default=1, metadata={
        "help": "torch threads per episode (fixed so results do not depend on the backend)"})
    limit: int = dataclasses.field(default=0, metadata={
        "help": "run at most this many new episodes, then report (0: all); rerun to continue"})
    plots: bool = dataclasses.field(default=True, metadata={"help": "write PNG plots of n / horizon sweeps"})

    def validate(self) -> None:
        self.tasks = [task_suffix(t) for t in self.tasks]
        self.methods = [check_method(m) for m in self.methods]
        if not self.tasks or not self.methods:
            raise ValueError("tasks and methods must not be empty.")
        for name in ("episodes", "image_size", "torch_threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}.")
        for name in ("num_candidates", "horizon"):
            values = getattr(self, name)
            if not values or any(v < 1 for v in values):
                raise ValueError(f"{name} must be a non-empty list of ints >= 1, got {values}.")
        if any(v < 1 for v in self.population):
            raise ValueError(f"population must be a list of ints >= 1, got {self.population}.")
        if self.seed < VALIDATION_SEED_START:
            raise ValueError(f"seed {self.seed} is below {VALIDATION_SEED_START}: seeds below it are training seeds "
                             f"(the models learn from them), so evaluation must not use them.")
        last = self.seed + self.episodes - 1
        if seed_split(self.seed) != seed_split(last):
            raise ValueError(f"seeds {self.seed}..{last} straddle the validation and evaluation splits (evaluation "
                             f"starts at {EVALUATION_SEED_START}); keep one run within one split.")
        for name in ("temperature", "rollout_temperature"):
            check_temperature(getattr(self, name), name)
        for name in ("rollout_temperature", "greedy_candidate"):
            if getattr(self, name) and not any(rolls_out_policy(m) for m in self.methods):
                raise ValueError(f"{name} {getattr(self, name)!r} applies to the policy-guided SITCOM methods, and "
                                 f"none of {self.methods} is one.")
        if self.execute != "plan" and not (self.execute.isdigit() and int(self.execute) >= 1):
            raise ValueError(f"execute must be 'plan' or an int >= 1, got {self.execute!r}.")
        if self.domain not in DOMAINS:
            raise ValueError(f"domain must be one of {DOMAINS}, got {self.domain!r}.")
        if self.backend not in ("serial", "ray"):
            raise ValueError(f"backend must be 'serial' or 'ray', got {self.backend!r}.")
        if self.videos < 0 or self.limit < 0 or self.num_cpus < 0 or self.num_gpus < 0:
            raise ValueError("videos, limit, num_cpus and num_gpus must be >= 0.")
        self._check_device()

    def _check_device(self) -> None:
        """Resolves ``device`` where the episodes run and checks ``num_gpus`` against it."""
        from sitcom_gym.devices import check_device_name, resolve_device

        check_device_name(self.device)
        if self.num_gpus and self.backend != "ray":
            raise ValueError(f"num_gpus {self.num_gpus:g} sets the GPUs of Ray tasks; backend {self.backend!r} "
                             f"runs none (its episodes run here, on --device).")
        if self.backend == "ray" and self.address:
            # The cluster's workers, not this machine, must have the device; they report it if not.
            if self.device == "auto":
                raise ValueError("device 'auto' would resolve on this machine, not on the cluster's workers; "
                                 "name the device (cpu, cuda, cuda:N, mps).")
        else:
            device = resolve_device(self.device)  # raises naming the device and the available ones
            if self.device == "auto":  # one name for every episode, stored in its spec
                self.device = str(device) if device.type != "cuda" else "cuda"
        if self.backend == "ray" and self.device.startswith("cuda") and not self.num_gpus:
            raise ValueError(f"device {self.device!r} on Ray needs --num-gpus > 0 (a task asking for no GPU "
                             f"sees none).")


def episode_specs(cfg: EvalConfig) -> list[EpisodeSpec]:
    """Every episode of the config: tasks x methods x (n, horizon for planners) x seeds."""
    specs = []
    for task, method in itertools.product(cfg.tasks, cfg.methods):
        if method_plans(method):
            sizes = cfg.population if method in TRAJOPT_METHODS and cfg.population else cfg.num_candidates
            guided = rolls_out_policy(method)  # the policy-guided options apply to these only
            grid = [dict(policy=cfg.policy or default_proposal_policy(method), num_candidates=n, horizon=h,
                         temperature=cfg.temperature,
                         execute=cfg.execute, world_model=(cfg.world_model or None) if "wm" in method else None,
                         rollout_temperature=cfg.rollout_temperature if guided else None,
                         greedy_candidate=cfg.greedy_candidate if guided else None)
                    for n, h in itertools.product(sizes, cfg.horizon)]
        else:
            grid = [{}]
        for params, i in itertools.product(grid, range(cfg.episodes)):
            specs.append(EpisodeSpec(task=task, method=method, seed=cfg.seed + i, domain=cfg.domain,
                                     image_size=cfg.image_size, torch_threads=cfg.torch_threads, device=cfg.device,
                                     video=i < cfg.videos, video_decisions=tuple(cfg.video_decisions), **params))
    return specs


def run(cfg: EvalConfig) -> dict:
    """Runs (or resumes) the evaluation of ``cfg`` and writes its reports; returns the summary."""
    from sitcom_gym.trainers.common import atomic_write_bytes, config_dict

    import yaml

    from . import report
    from .runner import run_specs

    out, store = Path(cfg.out), Path(cfg.store or cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out / "config.yaml", yaml.safe_dump(config_dict(cfg), sort_keys=False).encode())
    specs = episode_specs(cfg)
    t0 = time.perf_counter()
    results = run_specs(specs, store, backend=cfg.backend, address=cfg.address or None,
                        num_cpus=cfg.num_cpus or None, limit=cfg.limit or None, num_gpus=cfg.num_gpus)
    rows = report.aggregate(results, tasks=cfg.tasks)
    paths = report.write_reports(out, rows, results, cfg.tasks, config=config_dict(cfg), plots=cfg.plots)
    table = paths["table"].read_text()
    pending = len(specs) - len(results)
    print(table)
    if pending:
        print(f"{pending} of {len(specs)} episodes still pending: rerun the same command to continue.")
    print(f"{len(results)} episodes ({time.perf_counter() - t0:.0f}s this run); reports in {out}/: "
          + ", ".join(sorted(p.name for p in paths.values())))
    videos = sorted({v for r in results for v in r["videos"]})
    if videos:
        print(f"videos: {store / videos[0]}" + (f" (+{len(videos) - 1} more)" if len(videos) > 1 else ""))
    return {"rows": rows, "results": results, "pending": pending, "paths": paths, "table": table}


def parse_args(argv=None) -> EvalConfig:
    """The config from defaults < ``--config file.yaml`` < ``--field value``; bad input exits with code 2."""
    from sitcom_gym.trainers.common import parse_config

    try:
        return parse_config(EvalConfig, argv)
    except (ValueError, FileNotFoundError, TypeError) as err:
        print(f"sitcom-eval: error: {err}", file=sys.stderr)
        raise SystemExit(2) from None


def main(argv=None) -> int:
    """Console entry point of ``sitcom-eval`` / ``python -m sitcom_gym.eval``."""
    run(parse_args(argv))
    return 0
