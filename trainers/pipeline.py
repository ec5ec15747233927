"""Rebuild every shipped checkpoint from nothing with one resumable command.

    python -m sitcom_gym.trainers.pipeline --config configs/pipeline.yaml            # run, or resume
    python -m sitcom_gym.trainers.pipeline --config configs/pipeline.yaml --dry-run  # what would run, and how long
    python -m sitcom_gym.trainers.pipeline --config configs/pipeline.yaml --install  # then into sitcom_gym/checkpoints
    python -m sitcom_gym.trainers.pipeline --config configs/pipeline.yaml --only reward_regression  # one stage
    python -m sitcom_gym.trainers.pipeline --config configs/pipeline.yaml --with gpu_world_model  # + an optional group

The pipeline file lists stages, run in order. A stage is ``{name, module, config, args, inputs,
outputs}``: ``python -m <module> --config <state_dir>/<name>/config.yaml``, where that file is the
stage's ``config`` YAML updated with its ``args``. ``inputs`` are the files and folders it reads
(outputs of earlier stages, or data that must already exist), ``outputs`` what it makes;
``workdirs`` are further folders it owns (a trainer's run folder with its resumable checkpoint).

Optional stages. A stage with ``optional: GROUP`` runs only when ``--with GROUP`` names its group
(or ``--only`` names the stage); a plain run and ``--dry-run`` list it as optional and leave it
out of the time estimate. Only stages of optional groups may read an optional stage's outputs.

Resuming. Before a stage runs, its record (``<state_dir>/<name>/record.json``) stores a key: the
digest of its module name, its effective config and the digests of its inputs. A stage is skipped
when its record says done, its key is unchanged and its outputs are as it left them. A stage that
was stopped (record "running") or whose outputs were deleted is started again with the same
config: the trainers resume from their run folder's checkpoint, the collectors from their attempts
log, so a killed pipeline goes on at the stage and the step where it stopped.

Changed inputs. A stage whose config or inputs changed since its outputs were made is an error
that names the stage and the changed values, unless the change was made by this very run (an
earlier stage it reads was rebuilt): then its outputs are removed and it runs again. To rebuild a
stage on purpose, pass ``--rerun NAME`` (its outputs and workdirs are removed first); stages after
it that read its outputs follow. An input that changes while its stage runs is an error too.

Installing copies the final checkpoints into ``sitcom_gym/checkpoints/`` with a model card each and
their digests in ``MANIFEST.json``, only with ``--install``, after checking that each one loads.

Paths: stage paths (``inputs``, ``outputs``, ``workdirs`` and the values in ``args``) are relative
to the work folder (``--work-dir``, default: the current folder), where the stages run; ``config``
files and ``base`` are relative to the pipeline file's folder.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import fnmatch
import hashlib
import importlib
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

from sitcom_gym.atomic import atomic_write_text
from sitcom_gym.config import config_dict, load_yaml, make_config, upgrade_names

RECORD_VERSION = 1
TOP_LEVEL_KEYS = {"base", "work_dir", "state_dir", "runner", "digest_ignore", "shipped_refs", "not_checkpoint_fields",
                  "heartbeat_s", "stages", "overrides", "install"}
RUNNERS = ("subprocess", "inprocess")
# Checkpoint entries copied into a model card when present (top level or under "meta").
CARD_KEYS = ("step", "steps", "trained_steps", "train_seconds", "frames", "episodes", "transitions", "train_frames",
             "val_frames", "l_train", "curriculum", "perceptual_loss")


class PipelineError(RuntimeError):
    """A pipeline file, stage or input that cannot be used as it is; the message says which."""


# ---------------------------------------------------------------------- the pipeline file
@dataclasses.dataclass
class Stage:
    """One step of the pipeline: ``python -m module --config <config updated with args>``."""

    name: str = ""
    module: str = ""
    config: str = ""  # YAML file of the module's config, relative to the pipeline file
    args: dict = dataclasses.field(default_factory=dict)  # fields that override those of `config`
    config_class: str = ""  # "package.module:Class": the config is checked with it before anything runs
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    workdirs: tuple[str, ...] = ()  # further folders the stage owns (removed with --rerun)
    expected_minutes: float = 1.0  # for the progress estimate
    description: str = ""
    optional: str = ""  # the optional group it belongs to: it runs only with --with GROUP ("": always)

    def validate(self) -> None:
        if not re.fullmatch(r"[A-Za-z0-9_.-]+", self.name or ""):
            raise ValueError(f"stage name must be letters, digits, '_', '-' or '.', got {self.name!r}.")
        if self.optional and not re.fullmatch(r"[A-Za-z0-9_.-]+", self.optional):
            raise ValueError(f"optional (a group name) must be letters, digits, '_', '-' or '.', got "
                             f"{self.optional!r}.")
        if not self.module:
            raise ValueError("stage needs a module (python -m target).")
        if not isinstance(self.args, dict):
            raise ValueError(f"Config field 'args' expects a mapping of field: value, got {self.args!r}.")
        if not self.outputs:
            raise ValueError("stage needs at least one output (the file or folder it makes).")
        if not self.expected_minutes >= 0:
            raise ValueError(f"Config field 'expected_minutes' must be >= 0, got {self.expected_minutes}.")


@dataclasses.dataclass
class InstallEntry:
    """One checkpoint to install: a stage output, checked with ``loader`` before it is copied."""

    name: str = ""  # file name in the install folder
    source: str = ""  # the stage output to copy (relative to the work folder)
    loader: str = ""  # "package.module:callable" (dots allowed after the colon) that loads the file
    metrics_log: str = ""  # JSON-lines log whose last val_* figures go into the model card
    description: str = ""

    def validate(self) -> None:
        if not self.name or "/" in self.name or not self.source or ":" not in self.loader:
            raise ValueError(f"install entry needs a file name, a source and a 'module:callable' loader, got "
                             f"name={self.name!r}, source={self.source!r}, loader={self.loader!r}.")


@dataclasses.dataclass
class Pipeline:
    path: Path
    work_dir: Path
    state_dir: Path
    runner: str
    digest_ignore: tuple[str, ...]
    shipped_refs: tuple[str, ...]
    not_checkpoint_fields: tuple[str, ...]  # config fields whose values never name a checkpoint
    heartbeat_s: float
    stages: list[Stage]
    install_dir: Path
    install: list[InstallEntry]
    config_paths: dict  # stage name -> absolute path of its config file (or None)


def _merge_file(path: Path, seen=()) -> tuple[dict, dict]:
    """The file's top-level mapping with its ``base`` merged in (and ``overrides`` applied), plus
    each stage's config file resolved against the folder of the file that names it."""
    path = path.resolve()
    if path in seen:
        raise PipelineError(f"Pipeline file {path} includes itself through 'base'.")
    data = load_yaml(path)
    unknown = sorted(set(data) - TOP_LEVEL_KEYS)
    if unknown:
        raise PipelineError(f"Pipeline file {path}: unknown key(s) {unknown}; valid keys: {sorted(TOP_LEVEL_KEYS)}.")
    config_paths = {}
    if "base" in data:
        merged, config_paths = _merge_file(path.parent / str(data.pop("base")), (*seen, path))
        for key, value in data.items():
            if key != "overrides":
                merged[key] = value
    else:
        merged = dict(data)
    if "stages" in data:
        if not isinstance(data["stages"], list) or not all(isinstance(s, dict) for s in data["stages"]):
            raise PipelineError(f"Pipeline file {path}: 'stages' must be a list of mappings.")
        config_paths = {s.get("name"): (path.parent / s["config"]).resolve() if s.get("config") else None
                        for s in data["stages"]}
    overrides = data.get("overrides") or {}
    if not isinstance(overrides, dict):
        raise PipelineError(f"Pipeline file {path}: 'overrides' must map stage names to fields.")
    stages = {s.get("name"): s for s in merged.get("stages") or []}
    for name, changes in overrides.items():
        if name not in stages:
            raise PipelineError(f"Pipeline file {path}: 'overrides' names stage {name!r}, which is not a stage of "
                                f"{sorted(n for n in stages if n)}.")
        if not isinstance(changes, dict):
            raise PipelineError(f"Pipeline file {path}: overrides of stage {name!r} must be a mapping.")
        stage = dict(stages[name])
        for key, value in changes.items():
            if key == "args" and isinstance(value, dict) and isinstance(stage.get("args", {}), dict):
                stage["args"] = {**stage.get("args", {}), **value}
            else:
                stage[key] = value
        if "config" in changes:
            config_paths[name] = (path.parent / str(changes["config"])).resolve() if changes["config"] else None
        stages[name] = stage
    merged["stages"] = [stages[s.get("name")] for s in merged.get("stages") or []]
    return merged, config_paths


def load_pipeline(path: str | os.PathLike, work_dir: str | os.PathLike | None = None,
                  install_dir: str | os.PathLike | None = None) -> Pipeline:
    """Reads a pipeline file (with its ``base`` and ``overrides``) and checks its fields' types.

    Raises:
        PipelineError: no such file, a field of the wrong type, an unknown key, two stages of one
            name or one output made by two stages.
    """
    path = Path(path)
    try:
        data, config_paths = _merge_file(path)
    except (ValueError, FileNotFoundError) as err:  # load_yaml's errors name the file
        raise PipelineError(str(err)) from err
    work = Path(work_dir if work_dir is not None else data.get("work_dir", ".")).resolve()
    state_dir = Path(str(data.get("state_dir", "outputs/pipeline")))
    runner = str(data.get("runner", "subprocess"))
    if runner not in RUNNERS:
        raise PipelineError(f"Pipeline file {path}: runner must be one of {RUNNERS}, got {runner!r}.")
    stages, names, made_by = [], set(), {}
    for index, raw in enumerate(data.get("stages") or []):
        label = raw.get("name") or f"#{index + 1}"
        try:
            stage = make_config(Stage, raw)
        except (ValueError, TypeError) as err:
            raise PipelineError(f"Stage {label!r} in {path}: {err}") from None
        if stage.name in names:
            raise PipelineError(f"Pipeline file {path}: two stages are named {stage.name!r}.")
        names.add(stage.name)
        for out in stage.outputs:
            key = _norm(work, out)
            if key in made_by:
                raise PipelineError(f"Stage {stage.name!r}: output {out} is also an output of stage {made_by[key]!r}.")
            made_by[key] = stage.name
        stages.append(stage)
    if not stages:
        raise PipelineError(f"Pipeline file {path} has no stages.")
    optional_outputs = {_norm(work, out): stage for stage in stages if stage.optional for out in stage.outputs}
    for stage in stages:
        for inp in stage.inputs:
            maker = _producer(optional_outputs, _norm(work, inp))
            if maker is not None and not stage.optional:
                raise PipelineError(f"Stage {stage.name!r} reads {inp}, an output of stage {maker.name!r} of optional "
                                    f"group {maker.optional!r}; a stage that always runs cannot read it (make "
                                    f"{stage.name!r} optional too).")
    install = data.get("install") or {}
    if not isinstance(install, dict):
        raise PipelineError(f"Pipeline file {path}: 'install' must be a mapping with 'dir' and 'checkpoints'.")
    entries = []
    for raw in install.get("checkpoints") or []:
        try:
            entries.append(make_config(InstallEntry, raw))
        except (ValueError, TypeError) as err:
            raise PipelineError(f"Install entry {raw!r} in {path}: {err}") from None
    if install_dir is None:
        from sitcom_gym.catalog import CHECKPOINT_DIR

        install_dir = install.get("dir") or CHECKPOINT_DIR
        install_dir = path.parent / install_dir if not Path(install_dir).is_absolute() else Path(install_dir)
    try:
        heartbeat = float(data.get("heartbeat_s", 60))
        ignore = tuple(str(p) for p in data.get("digest_ignore", [".*", "__pycache__"]))
        refs = tuple(str(p) for p in data.get("shipped_refs", ["sitcom_gym/checkpoints"]))
        plain = tuple(str(p) for p in data.get("not_checkpoint_fields", []))
    except (TypeError, ValueError) as err:
        raise PipelineError(f"Pipeline file {path}: heartbeat_s must be a number and digest_ignore, shipped_refs, "
                            f"not_checkpoint_fields lists of strings ({err}).") from None
    return Pipeline(path.resolve(), work, work / state_dir, runner, ignore, refs, plain, heartbeat, stages,
                    Path(install_dir).resolve(), entries, {s.name: config_paths.get(s.name) for s in stages})


def _norm(work: Path, p: str | os.PathLike) -> str:
    return os.path.normpath(work / p)


def effective_config(pipe: Pipeline, stage: Stage, cls=None) -> dict:
    """The stage's config file updated with its ``args``: what the module is given. With ``cls``,
    the stage's config class, old names of renamed fields (``cls.RENAMED``) in either are replaced
    by the current ones (with a ``DeprecationWarning``)."""
    values, args = {}, stage.args
    path = pipe.config_paths.get(stage.name)
    if path is not None and not path.is_file():
        raise PipelineError(f"Stage {stage.name!r}: config file {path} does not exist.")
    try:
        values = load_yaml(path) if path is not None else {}
        if cls is not None:
            values = upgrade_names(cls, values, source=str(path))
            args = upgrade_names(cls, args, source=f"the args of stage {stage.name!r} in {pipe.path}")
    except ValueError as err:
        raise PipelineError(f"Stage {stage.name!r}: {err}") from None
    return {**values, **args}


def _upgraded(stage: Stage, config) -> dict:
    """A stage config recorded before a field of its config class was renamed, under the current names."""
    if not stage.config_class or not isinstance(config, dict):
        return config
    return upgrade_names(_import(stage.config_class), config, warn=False)


def _import(target: str):
    """``package.module:attr.attr`` -> the object."""
    module_name, _, attr = target.partition(":")
    obj = importlib.import_module(module_name)
    for part in attr.split(".") if attr else ():
        obj = getattr(obj, part)
    return obj


def _strings(value, field: str):
    """(field, string) for every string in a config value (lists walked)."""
    if isinstance(value, str):
        yield field, value
    elif isinstance(value, (list, tuple)):
        for item in value:
            yield from _strings(item, field)
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from _strings(item, f"{field}.{key}")


def check(pipe: Pipeline) -> dict[str, dict]:
    """Checks every stage before anything runs; returns each stage's effective config.

    Raises:
        PipelineError: naming the stage and the value: a config field of the wrong type, a config
            file or input that does not exist and that no earlier stage makes, an input made only by
            a later stage, an earlier stage's output read but not listed in ``inputs``, or a reference
            to the shipped checkpoints (the pipeline starts from nothing).
    """
    configs, made = {}, {}  # made: normalised output path -> stage
    later = {_norm(pipe.work_dir, out): s.name for s in pipe.stages for out in s.outputs}
    for stage in pipe.stages:
        cls = None
        if stage.config_class:
            try:
                cls = _import(stage.config_class)
            except (ImportError, AttributeError) as err:
                raise PipelineError(f"Stage {stage.name!r}: config_class {stage.config_class!r} cannot be imported "
                                    f"({err}).") from None
        values = full = effective_config(pipe, stage, cls)
        if cls is not None:
            try:
                full = config_dict(make_config(cls, values))
            except (ValueError, TypeError) as err:
                raise PipelineError(f"Stage {stage.name!r}: {err}") from None
        for field, text in (pair for key, value in full.items() for pair in _strings(value, key)):
            for ref in pipe.shipped_refs:
                if field in pipe.not_checkpoint_fields and "/" not in ref:
                    continue  # a value like feature_set 'base' that only shares a checkpoint's name
                if text == ref or ("/" in ref and ref in text):
                    raise PipelineError(f"Stage {stage.name!r}: field {field!r} = {text!r} reads the shipped "
                                        f"checkpoints ({ref!r}); a from-nothing pipeline takes it from an earlier "
                                        f"stage's output.")
        declared = {_norm(pipe.work_dir, p) for p in stage.inputs}
        for field, text in (pair for key, value in values.items() for pair in _strings(value, key)):
            key = _norm(pipe.work_dir, text) if text else ""
            maker = _producer(made, key) if text else None
            if maker is not None and key not in declared and _producer({d: 1 for d in declared}, key) is None:
                raise PipelineError(f"Stage {stage.name!r}: field {field!r} reads {text}, an output of stage "
                                    f"{maker!r}, but 'inputs' does not list it (its digest would not be "
                                    f"checked).")
        for inp in stage.inputs:
            key = _norm(pipe.work_dir, inp)
            if _producer(made, key) is not None:
                continue
            if key in later:
                raise PipelineError(f"Stage {stage.name!r}: input {inp} is made by stage {later[key]!r}, which comes "
                                    f"after it; reorder the stages.")
            if not os.path.exists(key):
                raise PipelineError(f"Stage {stage.name!r}: input {inp} does not exist ({key}) and no earlier stage "
                                    f"makes it.")
        for out in stage.outputs:
            made[_norm(pipe.work_dir, out)] = stage.name
        configs[stage.name] = values
    return configs


def _producer(made: dict, key: str):
    """The stage whose output is ``key`` or a folder holding it."""
    for out, name in made.items():
        if key == out or key.startswith(out + os.sep):
            return name
    return None


# ---------------------------------------------------------------------- digests and records
class Digests:
    """sha256 digests of files and folders, cached by (size, mtime) in ``cache_path``."""

    def __init__(self, cache_path: Path, ignore=(".*", "__pycache__")):
        self.cache_path, self.ignore = cache_path, tuple(ignore)
        try:
            self.cache = json.loads(cache_path.read_text())
        except (OSError, ValueError):
            self.cache = {}

    def file(self, path: Path) -> str:
        st = path.stat()
        hit = self.cache.get(str(path))
        if hit and hit[0] == st.st_size and hit[1] == st.st_mtime_ns:
            return hit[2]
        h = hashlib.sha256()
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
        self.cache[str(path)] = [st.st_size, st.st_mtime_ns, h.hexdigest()]
        return h.hexdigest()

    def of(self, path: Path) -> str | None:
        """``sha256:...`` of a file, or of a folder's (relative name, file digest) list; None if missing.
        Names matching ``ignore`` (caches, temporary files) are left out."""
        path = Path(path)
        if path.is_file():
            return "sha256:" + self.file(path)
        if not path.is_dir():
            return None
        h = hashlib.sha256()
        for root, dirs, files in os.walk(path):
            dirs[:] = sorted(d for d in dirs if not self._ignored(d))
            for name in sorted(f for f in files if not self._ignored(f)):
                full = Path(root) / name
                h.update(f"{full.relative_to(path).as_posix()}\t{self.file(full)}\n".encode())
        return "folder-sha256:" + h.hexdigest()

    def _ignored(self, name: str) -> bool:
        return any(fnmatch.fnmatch(name, pattern) for pattern in self.ignore)

    def save(self) -> None:
        atomic_write_text(self.cache_path, json.dumps(self.cache))


def _canonical(value) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)


def stage_key(stage: Stage, config: dict, inputs: dict) -> str:
    return hashlib.sha256(_canonical({"module": stage.module, "config": config, "inputs": inputs}).encode()).hexdigest()


def code_digest(module: str) -> str | None:
    """Digest of the module's source file (recorded; a change is reported, not acted on)."""
    try:
        spec = importlib.util.find_spec(module)
    except (ImportError, ValueError):
        return None
    if spec is None or not spec.origin or not os.path.isfile(spec.origin):
        return None
    return hashlib.sha256(Path(spec.origin).read_bytes()).hexdigest()


def read_record(pipe: Pipeline, name: str) -> dict | None:
    path = pipe.state_dir / name / "record.json"
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except ValueError:
        raise PipelineError(f"Stage {name!r}: its record {path} is not valid JSON; delete it and pass --rerun "
                            f"{name}.") from None


def write_record(pipe: Pipeline, name: str, record: dict) -> None:
    atomic_write_text(pipe.state_dir / name / "record.json", json.dumps(record, indent=1))


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _changes(old: dict, new: dict, prefix: str) -> list[str]:
    shown = lambda d, k: repr(d[k]) if k in d else "(absent)"  # noqa: E731
    return [f"{prefix}{k}: {shown(old, k)} -> {shown(new, k)}"
            for k in sorted(set(old) | set(new)) if old.get(k, KeyError) != new.get(k, KeyError)]


# ---------------------------------------------------------------------- progress
def fmt_duration(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    if seconds < 60:
        return f"{seconds} s"
    if seconds < 3600:
        return f"{seconds // 60} min {seconds % 60:02d} s"
    return f"{seconds // 3600} h {seconds % 3600 // 60:02d} min"


class Progress:
    """Per-stage and overall progress, with time left estimated from the stages' expected
    durations, scaled by how the stages run so far compare with theirs.

    The scale is shrunk towards 1 by ``prior_s`` seconds of expected time, so that one short stage
    that ran 4x slow (a collection beside another job) does not multiply every later stage by 4.
    """

    def __init__(self, stages: list[Stage], quiet: bool = False, prior_s: float = 3600.0):
        self.expected = {s.name: 60.0 * s.expected_minutes for s in stages}
        self.order = [s.name for s in stages]
        self.finished: set[str] = set()
        self.spent: dict[str, float] = {}  # seconds a resumed stage ran before this invocation
        self.measured, self.predicted = 0.0, 0.0  # stages run from start to end in this invocation
        self.quiet = quiet
        self.prior_s = prior_s

    def scale(self) -> float:
        ratio = (self.measured + self.prior_s) / (self.predicted + self.prior_s)
        return min(4.0, max(0.25, ratio))

    def left(self, current: str | None = None, elapsed: float = 0.0) -> float:
        rest = sum(self.expected[n] for n in self.order if n not in self.finished and n != current)
        if current is not None:
            exp = self.expected[current] * self.scale()
            rest = rest * self.scale() + max(exp - self.spent.get(current, 0.0) - elapsed, 0.1 * exp)
            return rest
        return rest * self.scale()

    def done_fraction(self, current: str | None = None, elapsed: float = 0.0) -> float:
        total = sum(self.expected.values()) or 1.0
        done = sum(self.expected[n] for n in self.finished)
        if current is not None:
            done += min((self.spent.get(current, 0.0) + elapsed) / self.scale(), self.expected[current])
        return min(1.0, done / total)

    def say(self, text: str) -> None:
        if not self.quiet:
            print(f"pipeline: {text}", file=sys.stderr, flush=True)

    def status(self, name: str, text: str, elapsed: float | None = None) -> None:
        overall = (f"overall {100 * self.done_fraction(name if elapsed is not None else None, elapsed or 0):.0f}%, "
                   f"~{fmt_duration(self.left(name if elapsed is not None else None, elapsed or 0))} left")
        self.say(f"[{self.order.index(name) + 1}/{len(self.order)}] {name}: {text}; {overall}")


# ---------------------------------------------------------------------- running a stage
def _die_with_parent() -> None:  # runs in the child before exec (Linux): a killed pipeline takes its stage along
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def run_subprocess(pipe: Pipeline, stage: Stage, config_path: Path, log_path: Path, echo: bool,
                   on_start=lambda: None) -> None:
    """``python -m module --config path`` in the work folder; its output goes to ``log_path`` and,
    with ``echo``, to stderr. ``on_start`` is called once the child runs (threads start after the
    fork)."""
    cmd = [sys.executable, "-m", stage.module, "--config", str(config_path)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    with open(log_path, "ab") as log:
        log.write(f"\n=== {_now()} {' '.join(cmd)} (in {pipe.work_dir})\n".encode())
        log.flush()
        proc = subprocess.Popen(cmd, cwd=pipe.work_dir, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)

        def tee():
            for chunk in iter(lambda: os.read(proc.stdout.fileno(), 1 << 16), b""):
                log.write(chunk)
                log.flush()
                if echo:
                    sys.stderr.buffer.write(chunk)
                    sys.stderr.buffer.flush()

        reader = threading.Thread(target=tee, daemon=True)
        reader.start()
        on_start()
        try:
            code = proc.wait()
        except BaseException:  # Ctrl-C or a signal turned into an exception: stop the stage too
            proc.terminate()
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
            raise
        finally:
            reader.join(5)
    if code != 0:
        tail = log_path.read_text(errors="replace").splitlines()[-15:]
        raise PipelineError(f"Stage {stage.name!r} failed (python -m {stage.module} exited with {code}); log "
                            f"{log_path}, last lines:\n" + "\n".join(tail))


def run_inprocess(pipe: Pipeline, stage: Stage, config_path: Path) -> None:
    """Calls ``module.main(["--config", path])`` in this process (quick for tiny runs: torch is
    imported once), in the work folder."""
    cwd = os.getcwd()
    try:
        main = getattr(importlib.import_module(stage.module), "main")
        os.chdir(pipe.work_dir)
        main(["--config", str(config_path)])
    except SystemExit as err:
        if err.code not in (0, None):
            raise PipelineError(f"Stage {stage.name!r} failed (python -m {stage.module} exited with "
                                f"{err.code}).") from None
    except (KeyboardInterrupt, PipelineError):
        raise
    except Exception as err:
        raise PipelineError(f"Stage {stage.name!r} failed: {type(err).__name__}: {err}") from err
    finally:
        os.chdir(cwd)


def _remove(pipe: Pipeline, stage: Stage, progress: Progress) -> None:
    """Removes a stage's outputs and workdirs (only paths inside the work folder)."""
    for p in (*stage.outputs, *stage.workdirs):
        path = Path(_norm(pipe.work_dir, p))
        if path == pipe.work_dir or pipe.work_dir not in path.parents:
            raise PipelineError(f"Stage {stage.name!r}: refusing to remove {path}, which is not inside the work "
                                f"folder {pipe.work_dir}.")
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()
        else:
            continue
        progress.say(f"  removed {p}")


# ---------------------------------------------------------------------- the run
@dataclasses.dataclass
class Options:
    dry_run: bool = False
    until: str = ""
    rerun: tuple[str, ...] = ()
    adopt: tuple[str, ...] = ()
    install: bool = False
    quiet: bool = False
    only: tuple[str, ...] = ()  # run just these stages (their inputs must exist); the others are left as they are
    with_groups: tuple[str, ...] = ()  # optional groups to run beside the stages that always run


def _assess(pipe: Pipeline, stage: Stage, config: dict, digests: Digests, rebuilt: set, options: Options,
            planned: set) -> tuple[str, str, dict]:
    """(action, reason, input digests). Actions: skip, run, resume, rerun (remove its outputs
    first), wait (it reads outputs of stages still to run: ``planned``, or missing ones), adopt.
    ``rebuilt``: outputs made by this run (a stage reading them reruns instead of failing)."""
    record = read_record(pipe, stage.name)
    owned = [p for p in (*stage.outputs, *stage.workdirs) if os.path.exists(_norm(pipe.work_dir, p))]
    if stage.name in options.rerun:
        return "rerun", "--rerun", {}
    upstream = {_norm(pipe.work_dir, p) for p in stage.inputs} & planned
    inputs = {p: digests.of(Path(_norm(pipe.work_dir, p))) for p in stage.inputs}
    if any(v is None for v in inputs.values()) or upstream:
        return "wait", "decided when the stages it reads are done", inputs
    if stage.name in options.adopt:
        missing = [p for p in stage.outputs if not os.path.exists(_norm(pipe.work_dir, p))]
        if missing:
            raise PipelineError(f"Stage {stage.name!r}: --adopt needs its outputs, missing: {missing}.")
        return "adopt", "--adopt", inputs
    if record is None:
        if owned:
            raise PipelineError(f"Stage {stage.name!r}: {owned} already exist(s) but were not made by this pipeline "
                                f"(no record in {pipe.state_dir / stage.name}); move them away, or pass --adopt "
                                f"{stage.name} to record them as made from the current inputs and config.")
        return "run", "not built yet", inputs
    recorded = _upgraded(stage, record.get("config", {}))
    renamed_only = recorded == config and record.get("key") == stage_key(stage, record.get("config"), inputs)
    if record.get("key") != stage_key(stage, config, inputs) and not renamed_only:
        before = record.get("inputs", {})
        config_changes = ([f"module: {record.get('module')!r} -> {stage.module!r}"]
                          if record.get("module") != stage.module else [])
        config_changes += _changes(recorded, config, "config field ")
        changed = sorted(k for k in set(inputs) | set(before) if before.get(k) != inputs.get(k))
        if not config_changes and all(_norm(pipe.work_dir, k) in rebuilt for k in changed):
            return "rerun", "an input was rebuilt by this run", inputs
        changes = config_changes + [f"input {k}: {before.get(k, '(absent)')} -> {inputs.get(k, '(absent)')}"
                                    for k in changed]
        since = "was started" if record.get("status") != "done" else "made its outputs"
        raise PipelineError(f"Stage {stage.name!r}: its config or inputs changed since it {since} ("
                            + "; ".join(changes) + f"). Pass --rerun {stage.name} to rebuild it (removes "
                            f"{list(stage.outputs) + list(stage.workdirs)}), or restore them.")
    if record.get("status") != "done":
        return "resume", "stopped before the end: resuming", inputs
    now = {p: digests.of(Path(_norm(pipe.work_dir, p))) for p in stage.outputs}
    modified = [p for p, d in now.items() if d is not None and d != record.get("outputs", {}).get(p)]
    if modified:
        raise PipelineError(f"Stage {stage.name!r}: output(s) {modified} changed after the stage made them ("
                            + "; ".join(f"{record['outputs'].get(p)} -> {now[p]}" for p in modified)
                            + f"). Pass --rerun {stage.name} to rebuild it, or restore them.")
    if any(d is None for d in now.values()):
        return "resume", "an output is missing: running it again", inputs
    if record.get("code") and record.get("code") != code_digest(stage.module):
        return "skip", f"done (note: {stage.module} changed since; --rerun {stage.name} rebuilds it)", inputs
    return "skip", "done", inputs


def _lock(pipe: Pipeline):
    import fcntl

    pipe.state_dir.mkdir(parents=True, exist_ok=True)
    handle = open(pipe.state_dir / "lock", "w")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        raise PipelineError(f"Another pipeline run is using {pipe.state_dir} (its lock is held).") from None
    return handle


def _selected(pipe: Pipeline, options: Options) -> list[tuple[int, Stage]]:
    """(1-based position, stage) of the stages this run considers: those of ``--only``, else every
    stage outside the optional groups and those of the groups ``--with`` names."""
    if options.only:
        return [(i, s) for i, s in enumerate(pipe.stages, 1) if s.name in options.only]
    return [(i, s) for i, s in enumerate(pipe.stages, 1) if not s.optional or s.optional in options.with_groups]


def plan(pipe: Pipeline, configs: dict, digests: Digests, options: Options, progress: Progress) -> dict:
    """Assesses every stage before anything runs, so that a changed input or config is reported at
    once and the time estimate counts only the stages that will run. Stages that read outputs of
    stages still to run are decided when reached ("later")."""
    planned: set[str] = set()  # outputs of the stages that will run
    actions = {}
    width = max(len(s.name) for s in pipe.stages)
    selected = {s.name for _, s in _selected(pipe, options)}
    for index, stage in enumerate(pipe.stages, 1):
        if stage.name not in selected:
            if stage.optional and not options.only:
                progress.say(f"  {index:2d} {stage.name:{width}s} optional ~"
                             f"{fmt_duration(60.0 * stage.expected_minutes):>13s}  (optional group {stage.optional}: "
                             f"--with {stage.optional} runs it)")
            continue
        action, reason, _ = _assess(pipe, stage, configs[stage.name], digests, set(), options, planned)
        actions[stage.name] = action
        if action == "skip":
            progress.finished.add(stage.name)
        else:
            planned.update(_norm(pipe.work_dir, p) for p in stage.outputs)
        shown = "later" if action == "wait" else action
        progress.say(f"  {index:2d} {stage.name:{width}s} {shown:7s} ~{fmt_duration(progress.expected[stage.name]):>13s}"
                     f"  ({reason})")
        if stage.name == options.until:
            break
    progress.say(f"expected time for the stages to run: ~{fmt_duration(progress.left())} (the expected_minutes "
                 f"of {pipe.path.name})")
    return actions


def run_pipeline(pipe: Pipeline, options: Options) -> dict:
    """Runs (or resumes) the pipeline; returns {stage: action taken} (and ``installed``).
    With ``options.dry_run`` only the plan is made and printed."""
    names = [s.name for s in pipe.stages]
    for flag, values in (("--rerun", options.rerun), ("--adopt", options.adopt), ("--only", options.only),
                         ("--until", (options.until,) if options.until else ())):
        unknown = [v for v in values if v not in names]
        if unknown:
            raise PipelineError(f"{flag} names unknown stage(s) {unknown}; stages: {names}.")
    groups = sorted({s.optional for s in pipe.stages if s.optional})
    unknown = [g for g in options.with_groups if g not in groups]
    if unknown:
        raise PipelineError(f"--with names unknown optional group(s) {unknown}; groups: {groups}.")
    if options.only and options.with_groups:
        raise PipelineError("--only runs the stages it names, optional ones included; drop --with.")
    selected = [s for _, s in _selected(pipe, options)]
    chosen = [s.name for s in selected]
    if options.install and options.until and options.until != chosen[-1]:
        raise PipelineError("--install installs only after a full run; drop --until.")
    if options.only and (options.install or options.until):
        raise PipelineError("--only runs the stages it names and nothing else; drop --install and --until.")
    if options.only and set(options.rerun) - set(options.only):
        raise PipelineError(f"--rerun names stage(s) {sorted(set(options.rerun) - set(options.only))} that --only "
                            f"leaves out.")
    if not options.only:
        by_name = {s.name: s for s in pipe.stages}
        for name in (*options.rerun, *options.adopt, options.until):
            if name and name not in chosen:
                raise PipelineError(f"Stage {name!r} is in optional group {by_name[name].optional!r}, which this run "
                                    f"leaves out: add --with {by_name[name].optional}.")
        # an optional stage reading another group's outputs needs that group too
        made = {_norm(pipe.work_dir, out): s for s in pipe.stages for out in s.outputs}
        for stage in selected:
            for inp in stage.inputs:
                maker = _producer(made, _norm(pipe.work_dir, inp))
                if maker is not None and maker.name not in chosen:
                    raise PipelineError(f"Stage {stage.name!r} reads {inp}, an output of stage {maker.name!r} of "
                                        f"optional group {maker.optional!r}: add --with {maker.optional}.")
    configs = check(pipe)
    last = names.index(options.until) + 1 if options.until else len(names)
    progress = Progress([s for i, s in _selected(pipe, options) if i <= last], options.quiet)
    optional = sum(1 for s in pipe.stages if s.optional)
    progress.say(f"{pipe.path.name}: {len(names)} stages" + (f" ({optional} in optional groups {groups})" if optional
                                                             else "")
                 + f", work folder {pipe.work_dir}, records {pipe.state_dir}")
    lock = None if options.dry_run else _lock(pipe)
    digests = Digests(pipe.state_dir / "digest_cache.json", pipe.digest_ignore)
    try:
        actions = plan(pipe, configs, digests, options, progress)
        if options.dry_run:
            return actions
        digests.save()
        rebuilt: set[str] = set()  # outputs (re)made by this run
        for _, stage in _selected(pipe, options):
            config = configs[stage.name]
            action, reason, inputs = _assess(pipe, stage, config, digests, rebuilt, options, set())
            if action == "wait":
                raise PipelineError(f"Stage {stage.name!r}: input(s) "
                                    f"{[p for p, d in inputs.items() if d is None]} do not exist"
                                    + (" (--only runs no other stage to make them)." if options.only else "."))
            planned_action, actions[stage.name] = actions.get(stage.name), action
            if action == "skip":
                progress.finished.add(stage.name)
                if planned_action != "skip":  # the plan already listed it as done
                    progress.status(stage.name, reason)
            elif action == "adopt":
                record = {"version": RECORD_VERSION, "stage": stage.name, "status": "done", "module": stage.module,
                          "key": stage_key(stage, config, inputs), "config": config, "inputs": inputs,
                          "code": code_digest(stage.module), "adopted": _now(), "elapsed_s": None,
                          "outputs": {p: digests.of(Path(_norm(pipe.work_dir, p))) for p in stage.outputs}}
                write_record(pipe, stage.name, record)
                progress.finished.add(stage.name)
                progress.status(stage.name, "adopted its existing outputs as done (--adopt)")
            else:
                _run_stage(pipe, stage, action, reason, config, inputs, digests, progress)
                rebuilt.update(_norm(pipe.work_dir, p) for p in stage.outputs)
            digests.save()
            if stage.name == options.until:
                progress.say(f"stopped after {options.until} (--until).")
                return actions
        if options.only:
            progress.say(f"done: {', '.join(options.only)} (--only).")
        elif options.install:
            actions["installed"] = install(pipe, digests, progress)
        else:
            progress.say(f"all stages done. Nothing was installed; pass --install to copy the checkpoints into "
                         f"{pipe.install_dir}.")
    finally:
        if lock is not None:
            lock.close()
    return actions


def _run_stage(pipe, stage, action, reason, config, inputs, digests, progress) -> None:
    stage_dir = pipe.state_dir / stage.name
    if action == "rerun":
        record = None
        _remove(pipe, stage, progress)
        (stage_dir / "record.json").unlink(missing_ok=True)
        inputs = {p: digests.of(Path(_norm(pipe.work_dir, p))) for p in stage.inputs}
        missing = [p for p, d in inputs.items() if d is None]
        if missing:
            raise PipelineError(f"Stage {stage.name!r}: input(s) {missing} do not exist.")
    else:
        record = read_record(pipe, stage.name)
    config_path = stage_dir / "config.yaml"
    import yaml

    atomic_write_text(config_path, f"# {stage.name}: python -m {stage.module} --config {config_path}\n"
                      + yaml.safe_dump(config, sort_keys=False))
    previous = float((record or {}).get("elapsed_s") or 0.0)
    record = {"version": RECORD_VERSION, "stage": stage.name, "status": "running", "module": stage.module,
              "key": stage_key(stage, config, inputs), "config": config, "inputs": inputs,
              "code": code_digest(stage.module), "started": _now(), "elapsed_s": previous,
              "attempts": int((record or {}).get("attempts", 0)) + 1}
    write_record(pipe, stage.name, record)
    progress.spent[stage.name] = previous
    expected = progress.expected[stage.name]
    progress.status(stage.name, f"{reason}; expected ~{fmt_duration(expected)}" + (
        f", {fmt_duration(previous)} spent before: ~{fmt_duration(max(expected - previous, 0.1 * expected))} to go"
        if previous else ""), elapsed=0.0)
    stop = threading.Event()
    tick = time.monotonic()

    def heartbeat():  # also records the time spent, so that a pipeline killed with -9 resumes knowing it
        while not stop.wait(pipe.heartbeat_s):
            record["elapsed_s"] = previous + time.monotonic() - tick
            write_record(pipe, stage.name, record)
            progress.status(stage.name, f"running for {fmt_duration(time.monotonic() - tick)} (expected "
                            f"~{fmt_duration(progress.expected[stage.name])})", elapsed=time.monotonic() - tick)

    beat = threading.Thread(target=heartbeat, daemon=True)
    try:
        if pipe.runner == "subprocess":
            run_subprocess(pipe, stage, config_path, stage_dir / "log.txt", not progress.quiet, beat.start)
        else:
            beat.start()
            run_inprocess(pipe, stage, config_path)
    finally:
        stop.set()
        if beat.is_alive():
            beat.join()
        record["elapsed_s"] = previous + time.monotonic() - tick
        write_record(pipe, stage.name, record)
    elapsed = time.monotonic() - tick
    after = {p: digests.of(Path(_norm(pipe.work_dir, p))) for p in stage.inputs}
    moved = [p for p in inputs if after[p] != inputs[p]]
    if moved:
        raise PipelineError(f"Stage {stage.name!r}: input(s) {moved} changed while the stage ran ("
                            + "; ".join(f"{inputs[p]} -> {after[p]}" for p in moved)
                            + f"); its outputs may mix old and new data. Pass --rerun {stage.name}.")
    missing = [p for p in stage.outputs if not os.path.exists(_norm(pipe.work_dir, p))]
    if missing:
        raise PipelineError(f"Stage {stage.name!r}: python -m {stage.module} ended without making its output(s) "
                            f"{missing}; check 'outputs' against its config.")
    record.update(status="done", finished=_now(),
                  outputs={p: digests.of(Path(_norm(pipe.work_dir, p))) for p in stage.outputs})
    write_record(pipe, stage.name, record)
    if action == "run":
        progress.measured += elapsed
        progress.predicted += progress.expected[stage.name]
    progress.finished.add(stage.name)
    progress.status(stage.name, f"done in {fmt_duration(elapsed)}")


# ---------------------------------------------------------------------- installing
def _card_facts(path: Path) -> dict:
    from sitcom_gym.checkpoint_io import load_checkpoint

    state = load_checkpoint(path)
    facts = {}
    for source in (state, state.get("meta") if isinstance(state.get("meta"), dict) else {}):
        for key in CARD_KEYS:
            if key in source and key not in facts:
                facts[key] = source[key]
    if isinstance(state.get("metrics"), dict):
        facts["validation"] = state["metrics"]
    return facts


def _last_validation(log: Path) -> dict:
    last = {}
    if log.is_file():
        for line in log.read_text().splitlines():
            try:
                rec = json.loads(line)
            except ValueError:
                continue
            vals = {k: v for k, v in rec.items() if k.startswith("val_")}
            if vals:
                last = {"step": rec.get("step"), **vals}
    return last


def _data_line(pipe: Pipeline, path: str, digest: str) -> str:
    full = Path(_norm(pipe.work_dir, path))
    extra = ""
    if full.is_dir():
        episodes = len(list(full.glob("episode_*.hdf5")))
        extra = f", {episodes} episodes" if episodes else ""
    return f"- `{path}` ({digest}{extra})"


def model_card(pipe: Pipeline, entry: InstallEntry, stage: Stage, record: dict, sha: str, size: int) -> str:
    facts = _card_facts(Path(_norm(pipe.work_dir, entry.source)))
    validation = facts.pop("validation", None) or (
        _last_validation(Path(_norm(pipe.work_dir, entry.metrics_log))) if entry.metrics_log else {})
    wall = fmt_duration(record["elapsed_s"]) if record.get("elapsed_s") is not None else "not recorded (adopted)"
    lines = [f"# {entry.name}", "", entry.description or stage.description, "",
             f"- sha256: `{sha}` ({size} bytes)",
             f"- made by pipeline stage `{stage.name}`: `python -m {stage.module} --config <config below>` "
             f"(finished {record.get('finished') or record.get('adopted')}, stage wall time "
             f"{wall})",
             f"- pipeline file: `{pipe.path.name}`", "", "## Data (the stage's inputs)", ""]
    lines += [_data_line(pipe, p, d) for p, d in record.get("inputs", {}).items()] or ["- none"]
    lines += ["", "## Training (from the checkpoint)", ""]
    lines += [f"- {k}: {round(v, 1) if isinstance(v, float) else v}" for k, v in facts.items()] or ["- not recorded"]
    lines += ["", "## Validation", ""]
    lines += ([f"- {k}: {round(v, 4) if isinstance(v, float) else v}" for k, v in validation.items()]
              or ["- none recorded"])
    lines += ["", "## Config", "", "```json", json.dumps(record.get("config", {}), indent=1), "```", ""]
    return "\n".join(lines)


def install(pipe: Pipeline, digests: Digests, progress: Progress) -> list[str]:
    """Checks that every install entry is an unchanged output of a done stage and loads, then copies
    them (atomically) into the install folder with a model card each and ``MANIFEST.json``."""
    from sitcom_gym.atomic import atomic_write_bytes

    if not pipe.install:
        raise PipelineError(f"{pipe.path.name} lists no checkpoints under 'install'.")
    made = {_norm(pipe.work_dir, out): s for s in pipe.stages for out in s.outputs}
    plans = []
    for entry in pipe.install:
        src = Path(_norm(pipe.work_dir, entry.source))
        stage = next((s for out, s in made.items() if str(src) == out or str(src).startswith(out + os.sep)), None)
        if stage is None:
            raise PipelineError(f"Install entry {entry.name!r}: {entry.source} is not an output of any stage.")
        record = read_record(pipe, stage.name) or {}
        if record.get("status") != "done":
            raise PipelineError(f"Install entry {entry.name!r}: stage {stage.name!r} is not done.")
        recorded = record.get("outputs", {}).get(entry.source)
        if recorded is not None and recorded != digests.of(src):
            raise PipelineError(f"Install entry {entry.name!r}: {entry.source} changed after stage {stage.name!r} "
                                f"made it.")
        try:
            _import(entry.loader)(str(src))
        except Exception as err:
            raise PipelineError(f"Install entry {entry.name!r}: {entry.source} does not load with {entry.loader} "
                                f"({type(err).__name__}: {err}); nothing was installed.") from err
        sha = digests.file(src)
        plans.append((entry, src, stage, record, sha))
    pipe.install_dir.mkdir(parents=True, exist_ok=True)
    manifest_path = pipe.install_dir / "MANIFEST.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.is_file() else {}
    for entry, src, stage, record, sha in plans:
        payload = src.read_bytes()
        atomic_write_bytes(pipe.install_dir / entry.name, payload)
        card = Path(entry.name).stem + ".md"
        atomic_write_text(pipe.install_dir / card, model_card(pipe, entry, stage, record, sha, len(payload)))
        manifest[entry.name] = {"sha256": sha, "bytes": len(payload), "stage": stage.name, "source": entry.source,
                                "installed": _now(), "card": card}
        progress.say(f"installed {entry.name} (sha256 {sha[:12]}..., card {card})")
    atomic_write_text(manifest_path, json.dumps(manifest, indent=1))
    return [entry.name for entry, *_ in plans]


def compare_with_installed(pipe: Pipeline) -> dict[str, list[str]]:
    """For each install entry whose installed checkpoint records its trainer config, the fields
    where the stage's config (with the trainer's defaults) differs: a check that the pipeline
    encodes the recipe the shipped checkpoint was made with (checkpoints that record only their
    ``data_dirs`` are compared on those; fields renamed since a checkpoint was made under their
    new names). Path fields that the pipeline points at its own outputs (run folders, exports,
    init checkpoints, the VLAs of the ranker's locator and of the policy-consistency loss, the policy
    and world model of the imagination fine-tune) and the device are not compared."""
    from sitcom_gym.checkpoint_io import load_checkpoint

    configs = check(pipe)
    made = {_norm(pipe.work_dir, out): s for s in pipe.stages for out in s.outputs}
    out = {}
    for entry in pipe.install:
        installed = pipe.install_dir / entry.name
        stage = made.get(_norm(pipe.work_dir, entry.source))
        if not installed.is_file() or stage is None:
            continue
        state = load_checkpoint(installed)
        recorded = (state.get("meta") or {}).get("config") or state.get("train_config")
        if not isinstance(recorded, dict) and "data_dirs" in state:  # the dynamics trainer records only its data
            recorded = {"data_dirs": state["data_dirs"]}
        if not isinstance(recorded, dict) or not stage.config_class:
            continue
        recorded = _upgraded(stage, recorded)
        ours = config_dict(make_config(_import(stage.config_class), configs[stage.name]))
        ignore = {"out_dir", "export_path", "init_from", "init_checkpoint", "locator", "policy_loss_policy", "policy",
                  "world_model", "device"}  # the device a recipe runs on is not part of it
        out[entry.name] = [f"{k}: shipped {recorded.get(k)!r}, pipeline {ours.get(k)!r}" for k in sorted(ours)
                           if k not in ignore and k in recorded and recorded[k] != ours[k]]
    return out


# ---------------------------------------------------------------------- command line
def run(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=(__doc__ or "").strip().splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="See the module docstring (python -c 'import sitcom_gym.trainers.pipeline "
                                            "as p; help(p)') and the header of configs/pipeline.yaml.")
    parser.add_argument("--config", required=True, help="pipeline YAML file (e.g. configs/pipeline.yaml)")
    parser.add_argument("--work-dir", default=None, help="folder the stages run in (default: the file's work_dir, '.')")
    parser.add_argument("--dry-run", action="store_true",
                        help="print what would run and the expected time; run nothing")
    parser.add_argument("--until", default="", help="stop after this stage")
    parser.add_argument("--only", action="append", default=[],
                        help="run just this stage (repeat or comma-separate); its inputs must exist, and no other "
                             "stage is run or checked")
    parser.add_argument("--with", dest="with_groups", action="append", default=[], metavar="GROUP",
                        help="also run the stages of this optional group (repeat or comma-separate); a plain run "
                             "lists them as optional")
    parser.add_argument("--rerun", action="append", default=[],
                        help="rebuild this stage from scratch, removing its outputs and workdirs first (repeat or "
                             "comma-separate); to resume an interrupted rebuild, run again without --rerun")
    parser.add_argument("--adopt", action="append", default=[],
                        help="record this stage's existing outputs as made from the current inputs and config")
    parser.add_argument("--install", action="store_true",
                        help="after a full run, copy the checkpoints with model cards")
    parser.add_argument("--install-dir", default=None, help="install folder (default: sitcom_gym/checkpoints)")
    parser.add_argument("--compare-installed", action="store_true",
                        help="only list where each stage's config differs from its installed checkpoint's recorded one")
    parser.add_argument("--quiet", action="store_true", help="no progress lines, no stage output on the terminal")
    args = parser.parse_args(None if argv is None else [str(a) for a in argv])
    pipe = load_pipeline(args.config, args.work_dir, args.install_dir)
    if args.compare_installed:
        diffs = compare_with_installed(pipe)
        for name, lines in diffs.items():
            print(f"{name}: " + ("same recipe" if not lines else "differs:\n  " + "\n  ".join(lines)))
        return diffs
    split = lambda values: tuple(v for value in values for v in value.split(",") if v)  # noqa: E731
    options = Options(args.dry_run, args.until, split(args.rerun), split(args.adopt), args.install, args.quiet,
                      split(args.only), split(args.with_groups))
    return run_pipeline(pipe, options)


def main(argv=None) -> None:
    try:
        run(argv)
    except PipelineError as err:
        print(f"pipeline: error: {err}", file=sys.stderr)
        sys.exit(1)
    except KeyboardInterrupt:
        print("pipeline: interrupted; run the same command again to resume.", file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    main()
