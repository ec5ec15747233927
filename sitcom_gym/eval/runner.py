"""Running evaluation episodes: one episode per spec, serially or as Ray tasks, resumable.

Each finished episode is stored as one small JSON file
``<out>/episodes/<task>/<cell>/seed_<seed>.json`` (written to a temporary name and
renamed), after its videos. A stored episode is reused only when its key matches
(:func:`store_key`): the same spec, checkpoints of the same contents (SHA-1), the same code
(a SHA-1 of the source files that decide what an episode does, :data:`EPISODE_CODE`), the
same WidowX model files and the same versions of :data:`EPISODE_LIBRARIES`. So an
interruption loses at most the episodes in flight and never leaves a half-written result,
and neither a retrained model, changed env/policy/planner code nor a library upgrade is
ever reported under old results: a changed key is recomputed, never reused. Each result also records the git commit it ran
on (``"unknown"`` outside a git checkout). Workers return results and video bytes; only the
driver writes, so a Ray cluster needs no shared file system.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import json
import os
import subprocess
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from .methods import EpisodeSpec, build_agent, model_files

# 2: results carry the code digest and the commit; 3: and grasp statistics; 4: and the environment
RESULT_VERSION = 4
_DIGESTS: dict[tuple, str] = {}
_COMMITS: dict[str, str] = {}

# The modules whose source decides what an episode does (packages: every .py file under them).
EPISODE_CODE = ("sitcom_gym.envs", "sitcom_gym.policies", "sitcom_gym.planning", "sitcom_gym.world_model",
                "sitcom_gym.wrapper", "sitcom_gym.registration", "sitcom_gym.catalog", "sitcom_gym.config",
                "sitcom_gym.checkpoint_io", "sitcom_gym.eval.methods", "sitcom_gym.eval.runner")
# The libraries whose versions decide an episode's numbers (simulation, networks, env API).
EPISODE_LIBRARIES = ("mujoco", "torch", "gymnasium")


class RealStepRecorder(gym.Wrapper):
    """Remembers every real step (frame, reward, info): the SITCOM wrapper runs several per ``step``."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.frames, self.rewards, self.infos, self.actions = [obs["image"]], [], [], []
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.frames.append(obs["image"])
        self.rewards.append(float(reward))
        self.infos.append(info)
        self.actions.append(np.asarray(action, np.float32))
        return obs, reward, terminated, truncated, info


def model_digests(spec: EpisodeSpec) -> dict[str, str]:
    """SHA-1 of every checkpoint the spec loads (``"missing"`` for absent files), cached by mtime and size."""
    digests = {}
    for path in model_files(spec):
        try:
            digest = _file_sha1(path)
        except OSError:
            digests[str(path)] = "missing"
            continue
        digests[path.name if path.parent.name == "checkpoints" else str(path)] = digest
    return digests


def _file_sha1(path: Path) -> str:
    """SHA-1 of a file's bytes, cached by path, mtime and size."""
    stat = path.stat()
    key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    if key not in _DIGESTS:
        _DIGESTS[key] = hashlib.sha1(path.read_bytes()).hexdigest()
    return _DIGESTS[key]


def code_files(modules=None) -> dict[str, Path]:
    """``module/relative/path.py`` -> file of every source file of ``modules`` (default
    :data:`EPISODE_CODE`); no module is imported."""
    files = {}
    for name in modules or EPISODE_CODE:
        spec = importlib.util.find_spec(name)
        if spec is None:
            raise ImportError(f"Cannot find module {name!r} (EPISODE_CODE).")
        if spec.submodule_search_locations:
            for location in spec.submodule_search_locations:
                root = Path(location)
                for path in sorted(root.rglob("*.py")):
                    files[f"{name}/{path.relative_to(root).as_posix()}"] = path
        else:
            files[f"{name}.py"] = Path(spec.origin)
    return dict(sorted(files.items()))


def code_digest(modules=None) -> str:
    """SHA-1 over the names and contents of the source files of ``modules`` (default
    :data:`EPISODE_CODE`): the version of the code that decides an episode.

    Independent of where the checkout lives; any edit to any of those files changes it.
    """
    h = hashlib.sha1()
    for rel, path in code_files(modules).items():
        h.update(f"{rel}\0{_file_sha1(path)}\n".encode())
    return h.hexdigest()


def robot_model_digest() -> str:
    """SHA-1 over the names and contents of every file of the WidowX model folder the envs load
    from MuJoCo Menagerie (the ``MENAGERIE_ROOT`` copy when set): the arm's XML, its meshes and
    texture. ``"missing"`` when Menagerie cannot resolve the model."""
    import mujoco_menagerie

    from sitcom_gym.envs.robot import MENAGERIE_NAME

    try:
        root = Path(mujoco_menagerie.get(MENAGERIE_NAME).path())
        files = sorted(p for p in root.rglob("*") if p.is_file())
    except Exception:  # the package raises several error types (missing root, download)
        return "missing"
    h = hashlib.sha1()
    for path in files:
        h.update(f"{path.relative_to(root).as_posix()}\0{_file_sha1(path)}\n".encode())
    return h.hexdigest()


def environment_digests() -> dict[str, str]:
    """What an episode depends on outside this package: ``robot_model`` (:func:`robot_model_digest`)
    and the version of each of :data:`EPISODE_LIBRARIES`, so a library upgrade reruns stored episodes."""
    versions = {name: str(importlib.import_module(name).__version__) for name in EPISODE_LIBRARIES}
    return {"robot_model": robot_model_digest(), **versions}


def store_key(spec: EpisodeSpec) -> dict:
    """The fields a stored result of ``spec`` must hold, as now, to be reused: the result format
    (``version``), the checkpoints' digests (``models``), the episode code (``code``) and the
    environment (``environment``, :func:`environment_digests`)."""
    return {"version": RESULT_VERSION, "models": model_digests(spec), "code": code_digest(),
            "environment": environment_digests()}


def code_commit() -> str:
    """The git commit the package runs from, ``<sha>+dirty`` when tracked files differ from it,
    ``"unknown"`` when it is not run from a git checkout (or git is missing)."""
    import sitcom_gym

    digest = code_digest()
    if digest in _COMMITS:
        return _COMMITS[digest]
    root = Path(sitcom_gym.__file__).resolve().parent.parent

    def git(*args):
        out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=30)
        if out.returncode != 0:
            raise OSError(out.stderr.strip())
        return out.stdout.strip()

    try:
        # The package must be the checkout's own, not a copy inside some other repository.
        if Path(git("rev-parse", "--show-toplevel")).resolve() != root:
            raise OSError("the package is not at the top of its git checkout")
        commit = git("rev-parse", "HEAD")
        if git("status", "--porcelain", "--untracked-files=no"):
            commit += "+dirty"
    except (OSError, subprocess.SubprocessError):
        commit = "unknown"
    _COMMITS[digest] = commit
    return commit


def _set_torch_threads(threads: int) -> None:
    # Fixed per episode so numerics (and so results) do not depend on the process that runs it.
    try:
        import torch
    except ImportError:
        return
    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)


def grasp_statistics(infos: list[dict], actions: np.ndarray) -> dict:
    """How an episode held its source object: from the real steps' infos and actions.

    Args:
        infos: each real step's info (``is_grasped``, as the WidowX tasks give it).
        actions: ``(steps, action_dim)`` executed actions.

    Returns:
        ``ever_grasped``; ``steps_held`` (steps with the source grasped); ``releases`` (grasped
        steps followed by one without); ``gripper_flips`` (sign changes of the gripper command
        between consecutive actions).
    """
    from sitcom_gym.catalog import GRIPPER

    held = np.array([bool(info["is_grasped"]) for info in infos])
    grip = np.sign(np.asarray(actions, np.float32)[:, GRIPPER])
    return {"ever_grasped": bool(held.any()), "steps_held": int(held.sum()),
            "releases": int(np.sum(held[:-1] & ~held[1:])), "gripper_flips": int(np.sum(grip[1:] != grip[:-1]))}


def run_episode(spec: EpisodeSpec) -> tuple[dict, dict[str, bytes]]:
    """Runs one episode of ``spec``.

    Returns:
        ``(result, files)``: the JSON-serialisable result and the video files it made
        (path relative to the output folder -> mp4 bytes).
    """
    import sitcom_gym

    _set_torch_threads(spec.torch_threads)
    key = store_key(spec)  # before loading, so the digests name the weights this episode uses
    commit = code_commit()
    env = RealStepRecorder(gym.make(sitcom_gym.widowx_id(spec.task), domain=spec.domain, image_size=spec.image_size))
    agent = build_agent(spec, env)
    planning_times, decision_times, candidate_views = [], [], []
    try:
        obs, _ = agent.env.reset(seed=spec.seed)
        if agent.reset is not None:
            agent.reset()
        done, t_start = False, time.perf_counter()
        while not done:
            decision = len(decision_times)
            t0 = time.perf_counter()
            if agent.act is None:
                want_rollouts = spec.video and decision in spec.video_decisions
                agent.env.return_rollouts = want_rollouts
                agent.env.record_timings = True
                obs, _, terminated, truncated, info = agent.env.step(None)
                plan = info["sitcom"]
                planning_times.append(float(plan["timings"]["planning"]))
                if want_rollouts and plan.get("rollouts") is not None:
                    candidate_views.append((decision, len(env.frames) - 1 - len(plan["executed_actions"]),
                                            np.asarray(plan["rollouts"]), int(plan["chosen_index"]),
                                            np.asarray(plan["candidate_scores"], float)))
            else:
                obs, _, terminated, truncated, info = agent.env.step(agent.act(obs))
            decision_times.append(time.perf_counter() - t0)
            done = terminated or truncated
        total_time = time.perf_counter() - t_start
    finally:
        agent.env.close()

    steps = len(env.actions)
    actions = np.stack(env.actions).astype(np.float32)
    last = env.infos[-1]
    base = f"videos/{spec.task}/{spec.cell_slug()}_seed{spec.seed}"
    files = {}
    if spec.video:
        files[f"{base}.mp4"] = _mp4_bytes(env.frames, scale=max(1, 256 // spec.image_size))
        if candidate_views:
            files[f"{base}_candidates.mp4"] = _mp4_bytes(candidate_frames(candidate_views, env.frames), scale=1)
    result = {
        **key,
        "spec": spec.to_dict(),
        "commit": commit,
        "instruction": obs["instruction"],
        "success": bool(last["is_success"]),
        "partial_success": bool(last["partial_success"]),
        "ever_success": any(bool(i["is_success"]) for i in env.infos),
        "steps": steps,
        "decisions": len(decision_times),
        "return": float(np.sum(env.rewards)),
        "final_reward": float(env.rewards[-1]),
        "actions_sha1": hashlib.sha1(actions.tobytes()).hexdigest(),
        "grasp": grasp_statistics(env.infos, actions),
        "videos": sorted(files),
        # Wall-clock figures vary between runs; everything above is a function of the spec.
        "timing": {
            "total_s": total_time,
            "per_action_s": total_time / steps,
            "per_decision_s": float(np.mean(decision_times)),
            "planning_per_decision_s": float(np.mean(planning_times)) if planning_times else None,
        },
    }
    return result, files


def _mp4_bytes(frames, scale: int) -> bytes:
    from sitcom_gym.video import write_mp4

    with tempfile.TemporaryDirectory() as tmp:
        path = write_mp4(Path(tmp) / "v.mp4", frames, fps=5, scale=scale)
        return path.read_bytes()


def candidate_frames(views, real_frames, scale: int = 2) -> list[np.ndarray]:
    """Video frames showing, for each planned decision, the real frame and the n imagined rollouts.

    Args:
        views: ``[(decision, real_step, rollouts (n, l + 1, H, W, 3), chosen, scores), ...]``.
        real_frames: the episode's real frames (for the left-most panel).
        scale: integer upscaling of each panel.

    The chosen candidate has a green border, the others grey; each panel is labelled with
    its score.
    """
    import cv2

    out = []
    for decision, real_step, rollouts, chosen, scores in views:
        n, length = rollouts.shape[:2]
        for t in range(length):
            real = real_frames[min(real_step + t, len(real_frames) - 1)]
            panels = [_panel(real, f"real t={real_step + t}", (255, 255, 255), scale)]
            for i in range(n):
                colour = (0, 200, 0) if i == chosen else (110, 110, 110)
                panels.append(_panel(rollouts[i, t], f"#{i} {scores[i]:.2f}", colour, scale))
            strip = np.concatenate(panels, axis=1)
            header = np.zeros((14, strip.shape[1], 3), np.uint8)
            cv2.putText(header, f"decision {decision}: {n} candidates, step {t}/{length - 1} (green = chosen)",
                        (3, 10), cv2.FONT_HERSHEY_SIMPLEX, 0.32, (255, 255, 255), 1, cv2.LINE_AA)
            out.append(np.concatenate([header, strip], axis=0))
    return out


def _panel(image, label: str, colour, scale: int) -> np.ndarray:
    import cv2

    img = np.asarray(image, np.uint8)
    img = cv2.resize(img, (img.shape[1] * scale, img.shape[0] * scale), interpolation=cv2.INTER_NEAREST)
    img = cv2.copyMakeBorder(img, 3, 3, 3, 3, cv2.BORDER_CONSTANT, value=colour)
    cv2.putText(img, label, (5, 13), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 0), 1, cv2.LINE_AA)
    return img


# ---------------------------------------------------------------------- result files
def result_path(out: str | os.PathLike, spec: EpisodeSpec) -> Path:
    return Path(out) / "episodes" / spec.task / spec.cell_slug() / f"seed_{spec.seed}.json"


def _atomic_write(path: Path, payload: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def store_result(out: str | os.PathLike, spec: EpisodeSpec, result: dict, files: dict[str, bytes]) -> Path:
    """Writes an episode's videos, then its result JSON (its presence marks the episode done)."""
    for rel, payload in files.items():
        _atomic_write(Path(out) / rel, payload)
    path = result_path(out, spec)
    _atomic_write(path, json.dumps(result, indent=1, sort_keys=True).encode())
    return path


def load_result(out: str | os.PathLike, spec: EpisodeSpec) -> dict | None:
    """The stored result of ``spec``, or ``None`` if it is missing, unreadable, of another spec, or
    made under another :func:`store_key` (checkpoints, episode code, robot model or library versions
    that have changed since): then the episode is run again."""
    path = result_path(out, spec)
    try:
        result = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if result.get("version") != RESULT_VERSION or not isinstance(result.get("spec"), dict):
        return None
    stored = result["spec"]
    # Video options do not change what an episode does; a wanted but missing video reruns it.
    if _without_video(stored) != _without_video(spec.to_dict()) or (spec.video and not result.get("videos")):
        return None
    if any(result.get(field) != value for field, value in store_key(spec).items()):
        return None
    return result


def _without_video(spec_dict: dict) -> dict:
    return {k: v for k, v in spec_dict.items() if k not in ("video", "video_decisions")}


# ---------------------------------------------------------------------- running many
def run_specs(specs: list[EpisodeSpec], out: str | os.PathLike, backend: str = "serial", address: str | None = None,
              num_cpus: int | None = None, limit: int | None = None, num_gpus: float = 0) -> list[dict]:
    """Runs every spec not already stored in ``out``; returns all their results (in spec order).

    Args:
        specs: the episodes.
        out: output folder (results are stored as they finish).
        backend: ``"serial"`` or ``"ray"``.
        address: Ray cluster address (``None``: start a local Ray instance).
        num_cpus: CPUs of the local Ray instance (``None``: all).
        limit: run at most this many new episodes (the rest stay pending; rerun to continue).
        num_gpus: GPUs each Ray task asks for (:func:`ray_task_options`; ``"ray"`` only).

    Raises:
        ValueError: unknown backend, or ``num_gpus`` that is negative or given for ``"serial"``.
        ImportError: ``backend="ray"`` without Ray installed.
    """
    from sitcom_gym.trainers.common import progress

    if backend not in ("serial", "ray"):
        raise ValueError(f"backend must be 'serial' or 'ray', got {backend!r}.")
    ray_task_options(num_gpus)  # checks the value before any episode runs
    if num_gpus and backend != "ray":
        raise ValueError(f"num_gpus={num_gpus!r} sets the GPUs of Ray tasks; backend {backend!r} runs none.")
    done = {spec: load_result(out, spec) for spec in specs}
    pending = [s for s in specs if done[s] is None]
    if limit is not None:
        pending = pending[: max(0, int(limit))]
    bar = progress(total=len(pending), desc=f"eval ({backend})", unit="ep")  # off when SITCOM_NO_PROGRESS is set
    successes = 0

    def finished(spec, result, files):
        nonlocal successes
        store_result(out, spec, result, files)
        done[spec] = result
        successes += result["success"]
        bar.set_postfix_str(f"{spec.task} {spec.method} seed {spec.seed} {'ok' if result['success'] else 'fail'}; "
                            f"{successes}/{bar.n + 1} succeeded")
        bar.update(1)

    try:
        if backend == "serial" or not pending:
            for spec in pending:
                finished(spec, *run_episode(spec))
        else:
            _run_ray(pending, finished, address, num_cpus, num_gpus)
    finally:
        bar.close()
    return [done[s] for s in specs if done[s] is not None]


def _episode_task(spec_dict: dict):
    """A Ray task: one episode from its spec (module-level so Ray pickles it by reference)."""
    return run_episode(EpisodeSpec.from_dict(spec_dict))


def ray_task_options(num_gpus: float = 0) -> dict:
    """The ``ray.remote`` options of one episode's task: one CPU, one retry, and ``num_gpus`` GPUs
    (a fraction shares a GPU between tasks; 0 asks for none, and Ray then hides every GPU from the task).

    Raises:
        ValueError: ``num_gpus`` is negative or not a number.
    """
    if isinstance(num_gpus, bool) or not isinstance(num_gpus, (int, float)) or not num_gpus >= 0:
        raise ValueError(f"num_gpus must be a number >= 0, got {num_gpus!r}.")
    options = {"num_cpus": 1, "max_retries": 1}
    if num_gpus:
        options["num_gpus"] = num_gpus
    return options


def _run_ray(pending, finished, address, num_cpus, num_gpus=0) -> None:
    try:
        import ray
    except ImportError as err:
        raise ImportError("backend='ray' needs Ray: pip install 'sitcom-gym[distributed]'.") from err
    started = False
    if not ray.is_initialized():
        env_vars = {k: os.environ[k] for k in ("MENAGERIE_ROOT", "MUJOCO_GL", "RL_LOGGING_LEVEL", "PYTHONPATH")
                    if k in os.environ}
        kwargs = {"address": address} if address else {"num_cpus": num_cpus}
        ray.init(**kwargs, include_dashboard=False, log_to_driver=False,
                 runtime_env={"env_vars": env_vars} if env_vars else None)
        started = True
    try:
        remote = ray.remote(**ray_task_options(num_gpus))(_episode_task)
        refs = {remote.remote(spec.to_dict()): spec for spec in pending}
        try:
            while refs:
                ready, _ = ray.wait(list(refs), num_returns=1)
                for ref in ready:
                    spec = refs.pop(ref)
                    finished(spec, *ray.get(ref))
        except BaseException:
            for ref in refs:
                ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            ray.shutdown()
