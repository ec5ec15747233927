"""Pieces every trainer shares: the run fields of its config (:class:`RunConfig`), config
parsing (dataclass + YAML + CLI), seeding, the device and the data-parallel processes
(:func:`start_run`), atomic checkpoints that resume, a JSON-lines metrics log, progress bars.

Config and checkpoint I/O live in :mod:`sitcom_gym.config` and
:mod:`sitcom_gym.checkpoint_io` (the models use them too), device names in
:mod:`sitcom_gym.devices`; they are re-exported here.

A trainer reads top to bottom (CleanRL style)::

    @dataclasses.dataclass
    class MyConfig(RunConfig):            # out_dir, seed, device, ... plus the trainer's own fields
        model: ModelConfig = ...          # the model's config, nested

    cfg = parse_config(MyConfig)          # defaults < --config file.yaml < --field value
    run = start_run(cfg)                  # threads, seeds, device; torchrun's processes when launched so
    state = load_checkpoint(path) if resuming else None
    ...
    if run.is_main:
        save_checkpoint(path, {...})      # temp file + rename: never half-written

Data parallel: launched by ``torchrun --nproc_per_node N`` (the environment variables ``RANK``,
``WORLD_SIZE``, ``LOCAL_RANK``), :func:`start_run` joins the process group (nccl on GPUs, gloo on
CPUs). Each process draws the same global batch, keeps its shard (:meth:`DataParallel.shard`)
and steps a ``DistributedDataParallel`` copy of the model, so N processes follow the data order
of one; process 0 alone writes checkpoints and logs.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import json
import os
import random
from pathlib import Path
from typing import ClassVar

import numpy as np

# Re-exported so a trainer imports everything it needs from one place.
from sitcom_gym.atomic import atomic_write_bytes, atomic_write_text  # noqa: F401
from sitcom_gym.checkpoint_io import load_checkpoint, save_checkpoint  # noqa: F401
from sitcom_gym.config import config_changes, config_dict, load_yaml, make_config, parse_config  # noqa: F401
from sitcom_gym.devices import (DEVICE_NAMES, PRECISIONS, autocast, check_device_name, check_precision,  # noqa: F401
                                check_precision_name, resolve_device)


# ---------------------------------------------------------------------- validation
def check_ranges(config, *, at_least_one: tuple = (), positive: tuple = (), non_negative: tuple = ()) -> None:
    """Raise a ``ValueError`` naming the first field of ``config`` out of its range.

    Args:
        config: a trainer's config dataclass; its class name prefixes the message.
        at_least_one: fields that must be >= 1 (counts, sizes, intervals).
        positive: fields that must be finite and > 0 (learning rates, scales).
        non_negative: fields that must be >= 0 (loss weights); NaN fails too.
    """
    prefix = type(config).__name__
    for name in at_least_one:
        if not getattr(config, name) >= 1:
            raise ValueError(f"{prefix}.{name} must be >= 1, got {getattr(config, name)}.")
    for name in positive:
        value = getattr(config, name)
        if not (value > 0 and np.isfinite(value)):
            raise ValueError(f"{prefix}.{name} must be > 0, got {value}.")
    for name in non_negative:
        if not getattr(config, name) >= 0:
            raise ValueError(f"{prefix}.{name} must be >= 0, got {getattr(config, name)}.")


# ---------------------------------------------------------------------- the run fields
@dataclasses.dataclass
class RunConfig:
    """The run fields every trainer's config inherits: where a run writes, how it is seeded, how
    often it saves and logs, and where it computes. A trainer gives ``out_dir`` (and where it
    differs, another field) its own default with :func:`run_field`."""

    # Run fields a resumed run may change; a trainer adds its own (e.g. ``steps``).
    RESUMABLE: ClassVar[frozenset] = frozenset({"checkpoint_every", "log_every", "num_threads", "resume", "device"})

    out_dir: str = dataclasses.field(default="outputs/runs/run", metadata={
        "help": "run folder: checkpoint, metrics, exported model"})
    seed: int = dataclasses.field(default=0, metadata={"help": "seed of the initialisation and of every batch"})
    resume: bool = dataclasses.field(default=True, metadata={
        "help": "resume from out_dir/checkpoint.pt when it exists (false: start again)"})
    checkpoint_every: int = dataclasses.field(default=250, metadata={
        "help": "write the run checkpoint every N steps (and at the end)"})
    log_every: int = dataclasses.field(default=50, metadata={"help": "log the mean losses every N steps"})
    num_threads: int = dataclasses.field(default=2, metadata={"help": "torch CPU threads (per process)"})
    device: str = dataclasses.field(default="auto", metadata={
        "help": "auto (cuda, else mps, else cpu), cpu, cuda, cuda:N or mps; under torchrun each process takes "
                "cuda:LOCAL_RANK"})
    precision: str = dataclasses.field(default="fp32", metadata={
        "help": "fp32, or bf16 (torch.autocast around the forward pass and the loss)"})

    def validate(self) -> None:
        """Checks the run fields; a trainer's ``validate`` calls this first."""
        check_ranges(self, at_least_one=("checkpoint_every", "log_every", "num_threads"))
        check_device_name(self.device)
        check_precision_name(self.precision)


def run_field(name: str, default):
    """A trainer config's own default for the :class:`RunConfig` field ``name`` (same help text)::

        out_dir: str = run_field("out_dir", "outputs/runs/vla_base")
    """
    fields = {f.name: f for f in dataclasses.fields(RunConfig)}
    if name not in fields:
        raise ValueError(f"{name!r} is not a RunConfig field; choose from {sorted(fields)}.")
    return dataclasses.field(default=default, metadata=fields[name].metadata)


# ---------------------------------------------------------------------- seeding
def seed_everything(seed: int, deterministic_torch: bool = True) -> None:
    """Seeds Python, NumPy and torch (when installed) for a reproducible run."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    try:
        import torch
    except ImportError:
        return
    torch.manual_seed(seed)
    if deterministic_torch:
        torch.use_deterministic_algorithms(True, warn_only=True)


# ---------------------------------------------------------------------- device and processes
# Process 0 alone evaluates in the env and writes files while the others wait at the next collective.
COLLECTIVE_TIMEOUT = datetime.timedelta(hours=2)


@dataclasses.dataclass(frozen=True)
class RunContext:
    """Where a run computes: its device and precision and, under torchrun, its place among the
    processes (``rank`` of ``world_size``; one process otherwise).

    Attributes:
        device: the ``torch.device`` the model and its batches live on.
        precision: ``"fp32"`` or ``"bf16"`` (see :func:`sitcom_gym.devices.autocast`).
        rank: this process's index (0 writes the files).
        world_size: the number of processes.
    """

    device: object
    precision: str = "fp32"
    rank: int = 0
    world_size: int = 1

    @property
    def is_main(self) -> bool:
        """True in the process that writes checkpoints and logs (the only one without torchrun)."""
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    def record(self) -> dict:
        """What a checkpoint records of where it was trained."""
        return {"device": str(self.device), "precision": self.precision, "world_size": self.world_size}

    def autocast(self):
        """The context of the forward pass and the loss (nothing for fp32)."""
        return autocast(self.device, self.precision)

    def check_divides(self, name: str, size: int) -> None:
        """Raises ``ValueError`` unless global batch ``name`` of ``size`` rows splits evenly over the processes."""
        if size % self.world_size:
            raise ValueError(f"{name} {size} must be a multiple of the {self.world_size} processes (each takes an "
                             f"equal shard of every global batch).")

    def shard(self, batch):
        """This process's rows of a global batch: the ``rank``-th of ``world_size`` equal slices."""
        rows = len(batch) // self.world_size
        return batch[self.rank * rows:(self.rank + 1) * rows]

    def to_device(self, *tensors):
        """``tensors`` moved to the run's device (``None`` stays ``None``); one tensor alone is returned bare."""
        moved = tuple(t if t is None else t.to(self.device) for t in tensors)
        return moved[0] if len(moved) == 1 else moved

    def wrap(self, model):
        """``model`` in ``DistributedDataParallel`` when several processes run, else ``model`` itself.

        The wrapper averages the gradients over the processes in ``backward``; its construction
        copies process 0's weights and buffers to every process. The buffers are not sent again at
        each forward pass: the trainers' models keep no running statistics, so they stay equal.
        """
        if not self.distributed:
            return model
        from torch.nn.parallel import DistributedDataParallel

        return DistributedDataParallel(model, device_ids=[self.device.index] if self.device.type == "cuda" else None,
                                       forward_sync_buffers=False)

    def mean(self, *values: float):
        """The mean of each value over the processes (the values themselves with one process)."""
        if not self.distributed:
            return values[0] if len(values) == 1 else values
        import torch
        import torch.distributed as dist

        total = torch.tensor([float(v) for v in values], dtype=torch.float64, device=self.device)
        dist.all_reduce(total)
        means = (total / self.world_size).tolist()
        return means[0] if len(means) == 1 else tuple(means)

    def means(self, values: dict) -> dict:
        """``values`` (name -> number) with each number's mean over the processes (``values`` itself
        with one process)."""
        if not self.distributed or not values:
            return values
        return dict(zip(values, self.mean(*values.values(), 0.0)[:len(values)]))

    def barrier(self) -> None:
        """Waits until every process gets here (nothing with one process)."""
        if self.distributed:
            import torch.distributed as dist

            dist.barrier()

    @contextlib.contextmanager
    def main_first(self):
        """Runs the block in process 0 first, then in the others: they find the files it wrote (caches)."""
        if not self.is_main:
            self.barrier()
        yield
        if self.is_main:
            self.barrier()

    def close(self) -> None:
        """Leaves the process group (nothing with one process)."""
        import torch.distributed as dist

        if self.distributed and dist.is_initialized():
            dist.destroy_process_group()


def cpu_copy(module):
    """``module`` itself when it lives on the CPU, else a copy there: for the validation code that
    feeds CPU tensors (env rollouts, ``predict`` methods) during a run on another device."""
    import copy

    if all(t.device.type == "cpu" for t in [*module.parameters(), *module.buffers()]):
        return module
    return copy.deepcopy(module).cpu()


def main_process() -> bool:
    """True unless torchrun started this process as one other than process 0 (``RANK`` > 0)."""
    return int(os.environ.get("RANK", "0")) == 0


def _process_device(name: str, local_rank: int):
    """The device of torchrun process ``local_rank`` for device name ``name``."""
    import torch

    if name.startswith("cuda:"):
        raise ValueError(f"Under torchrun each process takes cuda:LOCAL_RANK; give device 'cuda' or 'auto', "
                         f"not {name!r}.")
    device = resolve_device(name)  # an unavailable device is an error here
    if device.type == "cuda":
        if local_rank >= torch.cuda.device_count():
            raise ValueError(f"torchrun process {local_rank} needs device cuda:{local_rank}; this machine has "
                             f"{torch.cuda.device_count()} CUDA device(s).")
        return torch.device("cuda", local_rank)
    if device.type != "cpu":
        raise ValueError(f"Several processes run on CUDA (nccl) or the CPU (gloo), not on device {str(device)!r} "
                         f"(from device {name!r}); give device 'cpu'.")
    return device


def start_run(cfg: RunConfig) -> RunContext:
    """Sets the torch threads and every seed, resolves ``cfg.device`` and ``cfg.precision`` and,
    when torchrun started this process (``WORLD_SIZE`` > 1), joins its process group.

    Raises:
        ValueError: a device this machine lacks (naming the available ones), a precision the
            device cannot use, or under torchrun a ``cuda:N`` device or one that several processes
            cannot share.
    """
    import torch

    torch.set_num_threads(cfg.num_threads)
    seed_everything(cfg.seed)
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    if world_size <= 1:
        device = resolve_device(cfg.device)
        check_precision(cfg.precision, device)
        return RunContext(device, cfg.precision)
    import torch.distributed as dist

    rank, local_rank = int(os.environ["RANK"]), int(os.environ.get("LOCAL_RANK", "0"))
    device = _process_device(cfg.device, local_rank)
    check_precision(cfg.precision, device)
    if not dist.is_initialized():
        if device.type == "cuda":
            torch.cuda.set_device(device)
            dist.init_process_group("nccl", timeout=COLLECTIVE_TIMEOUT, device_id=device)
        else:
            dist.init_process_group("gloo", timeout=COLLECTIVE_TIMEOUT)
    return RunContext(device, cfg.precision, rank, world_size)


# ---------------------------------------------------------------------- optimisation
def optimizer_step(optimizer, loss, parameters, lr: float, grad_clip: float) -> None:
    """Sets ``lr`` on every parameter group, back-propagates ``loss``, clips the gradient norm of
    ``parameters`` to ``grad_clip`` and steps ``optimizer``."""
    import torch

    for group in optimizer.param_groups:
        group["lr"] = lr
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(parameters, grad_clip)
    optimizer.step()


# ---------------------------------------------------------------------- metrics and progress
class MetricsLog:
    """Append-only JSON-lines log. On resume, lines past the checkpoint's step are dropped.

    A log that is not ``enabled`` (in the processes of a data-parallel run other than process 0)
    neither touches the file nor writes to it.
    """

    def __init__(self, path: str | os.PathLike, resume_step: int | None = None, enabled: bool = True):
        self.path = Path(path)
        self.enabled = enabled
        if not enabled:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if resume_step is None:
            self.path.write_text("")
        elif self.path.exists():
            kept = [line for line in self.path.read_text().splitlines()
                    if line.strip() and _json_or_none(line) and _json_or_none(line).get("step", 0) <= resume_step]
            atomic_write_bytes(self.path, ("\n".join(kept) + ("\n" if kept else "")).encode())

    def log(self, **values) -> None:
        if not self.enabled:
            return
        with open(self.path, "a") as fh:
            fh.write(json.dumps(values, default=float) + "\n")
            fh.flush()

    def read(self) -> list[dict]:
        return [json.loads(line) for line in self.path.read_text().splitlines() if line.strip()]


def _json_or_none(line: str):
    try:
        return json.loads(line)
    except json.JSONDecodeError:
        return None  # a line cut short by a kill is dropped


def progress(iterable=None, enabled: bool = True, **kwargs):
    """A tqdm progress bar (to stderr), disabled when SITCOM_NO_PROGRESS is set or not ``enabled``
    (in the processes of a data-parallel run other than process 0)."""
    from tqdm.auto import tqdm

    return tqdm(iterable, disable=not enabled or bool(os.environ.get("SITCOM_NO_PROGRESS")), dynamic_ncols=True,
                **kwargs)
