"""What an evaluation can run: one table of methods, each a small factory.

A method turns an :class:`EpisodeSpec` and a fresh env into an :class:`Agent`: the env to
step and either a greedy ``act(obs)`` or ``None`` when the env plans by itself (the SITCOM
wrapper's ``step(None)``). Besides the names in :data:`METHODS`, a method can be

- ``import:package.module:factory`` — ``factory(env)`` returns a policy (an object with
  ``act``, or a function ``obs -> action``), run greedily;
- a compact-VLA checkpoint path (``*.pt``), run greedily.

The proposal policy of the SITCOM methods (``spec.policy``) is resolved the same way, plus
the shipped names ``base``/``sft`` and ``random``. For the world-model methods an ``import:``
factory is given only the env's spaces (:class:`EnvSpaces`), not the env: a proposer that
read the simulator would imagine from the true state, so one that tries is refused.

Everything an episode does is a function of its spec: env reset, policy sampling and the
wrapper's first-action draws are all seeded with ``spec.seed``, so an episode gives the
same result in any process (serially or on Ray).
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import re
from pathlib import Path
from typing import Callable

import numpy as np

from sitcom_gym.catalog import SHIPPED_POLICIES, SHIPPED_REWARD_RANKER, SHIPPED_WORLD_MODELS, shipped_checkpoint
from sitcom_gym.registration import WIDOWX_TASKS

DOMAINS = ("sim", "bridge")


@dataclasses.dataclass(frozen=True)
class EpisodeSpec:
    """Everything one evaluation episode depends on (it travels to Ray workers as a dict).

    Planning fields (``policy``, ``num_candidates``, ``horizon``, ``temperature``,
    ``execute``, ``world_model``, ``rollout_temperature``, ``greedy_candidate``) are ``None``
    for methods that do not plan (the last two also for the policy-free ones).
    """

    task: str  # Gymnasium id suffix, e.g. "PutCarrotOnPlate"
    method: str
    seed: int
    domain: str = "sim"
    image_size: int = 64
    policy: str | None = None
    num_candidates: int | None = None
    horizon: int | None = None
    temperature: float | None = None
    execute: str | None = None  # "plan" or a number of actions, as text
    world_model: str | None = None
    rollout_temperature: float | None = None  # sampling temperature after each rollout's first action; None: greedy
    greedy_candidate: bool | None = None  # True: the policy's greedy action is one of the n first actions
    torch_threads: int = 1
    video: bool = False
    video_decisions: tuple = (0,)  # decisions whose candidate rollouts go in the video

    def __post_init__(self):
        if self.rollout_temperature == 0:  # greedy has one spelling, so one spec and one result file
            object.__setattr__(self, "rollout_temperature", None)
        if not self.greedy_candidate:  # likewise "off" (False or None) is one spec
            object.__setattr__(self, "greedy_candidate", None)

    @property
    def plans(self) -> bool:
        return method_plans(self.method)

    def cell(self) -> dict:
        """The fields that define a table cell (everything but the seed and video options)."""
        return {k: getattr(self, k) for k in ("task", "method", "domain", "image_size", "policy", "num_candidates",
                                              "horizon", "temperature", "execute", "world_model",
                                              "rollout_temperature", "greedy_candidate")}

    def cell_slug(self) -> str:
        """A file-system-safe name of the cell without the task (unique per cell)."""
        parts = [self.method]
        if self.plans:
            parts += [f"p-{self.policy}", f"n{self.num_candidates}", f"l{self.horizon}",
                      f"t{self.temperature:g}", f"x{self.execute}"]
            if self.rollout_temperature:
                parts.append(f"rt{self.rollout_temperature:g}")
            if self.greedy_candidate:
                parts.append("greedy")
            if self.world_model:
                parts.append(f"wm-{self.world_model}")
        if self.domain != "sim":
            parts.append(self.domain)
        if self.image_size != 64:
            parts.append(f"px{self.image_size}")
        slug = re.sub(r"[^A-Za-z0-9._-]+", "_", "__".join(parts))
        if len(slug) > 100 or slug != "__".join(parts):
            digest = hashlib.sha1("__".join(parts).encode()).hexdigest()[:8]
            slug = f"{slug[:90]}-{digest}"
        return slug

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["video_decisions"] = list(self.video_decisions)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "EpisodeSpec":
        d = dict(d)
        d["video_decisions"] = tuple(d.get("video_decisions", (0,)))
        return cls(**d)


@dataclasses.dataclass
class Agent:
    """What the runner steps: ``env`` and a greedy ``act`` (``None``: ``env.step(None)`` plans)."""

    env: object
    act: Callable[[dict], np.ndarray] | None
    reset: Callable[[], None] | None = None


@dataclasses.dataclass(frozen=True)
class Method:
    build: Callable[[EpisodeSpec, object], Agent]
    plans: bool
    help: str


# ---------------------------------------------------------------------- policies
class RandomPolicy:
    """Uniform random actions within the env's bounds (a lower bound; seeded)."""

    def __init__(self, low, high, seed: int | None = None):
        self.low, self.high = np.asarray(low, np.float32), np.asarray(high, np.float32)
        self.seed(seed)

    def seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, obs: dict) -> np.ndarray:
        return self.rng.uniform(self.low, self.high).astype(np.float32)

    def sample(self, obs_batch: dict, temperature: float = 1.0) -> np.ndarray:
        from sitcom_gym.policies.protocol import batch_size

        return self.rng.uniform(self.low, self.high, (batch_size(obs_batch), len(self.low))).astype(np.float32)

    def reset(self) -> None:
        """Stateless."""


_VLA_CACHE: dict[tuple, object] = {}  # one loaded network per checkpoint file version and process


def _vla(name_or_path: str, seed: int):
    """A shipped/checkpoint VLA, loaded once per process (again when its file changes), reseeded per episode."""
    from sitcom_gym.policies.adapters import load_policy

    path = _policy_file(name_or_path) or Path(name_or_path)
    try:
        stat = path.stat()
        key = (str(name_or_path), stat.st_mtime_ns, stat.st_size)
    except OSError:
        key = (str(name_or_path), None, None)  # load_policy raises the clear error
    if key not in _VLA_CACHE:
        for stale in [k for k in _VLA_CACHE if k[0] == key[0]]:
            del _VLA_CACHE[stale]
        _VLA_CACHE[key] = load_policy(name_or_path)
    policy = _VLA_CACHE[key]
    policy.seed(seed)
    policy.reset()
    return policy


class PrivilegedAccessError(AttributeError):
    """A proposal policy for imagined rollouts tried to read the simulator."""


class EnvSpaces:
    """What a proposal policy for imagined rollouts may know of its env: the spaces, nothing else.

    Reading any other attribute (``unwrapped``, ``get_sim_state``, ...) raises
    :class:`PrivilegedAccessError`.
    """

    def __init__(self, env, who: str):
        self.action_space, self.observation_space, self._who = env.action_space, env.observation_space, who

    def __getattr__(self, name):
        if name.startswith("__") or name == "_who":  # protocol probes (copy, pickle) and unpickling
            raise AttributeError(name)
        raise PrivilegedAccessError(
            f"{self._who} read env.{name}: world-model methods give proposal policies only the env's "
            f"action_space and observation_space, because a policy that reads the simulator would imagine from "
            f"the true state. Use an observation-only policy, or sitcom-envsim.")


def _import_object(ref: str):
    """``import:package.module:attr`` -> the attribute."""
    body = ref[len("import:"):]
    module_name, sep, attr = body.partition(":")
    if not sep or not module_name or not attr:
        raise ValueError(f"Import reference {ref!r} must look like 'import:package.module:factory'.")
    try:
        obj = importlib.import_module(module_name)
    except ImportError as err:
        raise ValueError(f"Cannot import module {module_name!r} of {ref!r}: {err}") from err
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"Module {module_name!r} has no attribute {attr!r} (from {ref!r}).")
        obj = getattr(obj, part)
    if not callable(obj):
        raise TypeError(f"{ref!r} must name a factory callable(env) -> policy, got {type(obj).__name__}.")
    return obj


def is_checkpoint_path(name: str) -> bool:
    return name.endswith(".pt") or Path(name).is_file()


def resolve_policy(name: str, env, seed: int, imagined: bool = False):
    """A Policy (act/sample/reset) for ``name``, seeded with ``seed``.

    Args:
        name: ``"base"``, ``"sft"``, ``"random"``, ``import:module:factory`` or a checkpoint path.
        env: the episode's env (bounds; passed to import factories).
        seed: the episode seed.
        imagined: the policy proposes for imagined rollouts: an import factory gets only
            :class:`EnvSpaces`, and a policy that reads the simulator is refused.

    Raises:
        ValueError: an unknown name, a bad import reference, or (``imagined``) a policy that
            reads the simulator.
        FileNotFoundError: a checkpoint path that does not exist.
    """
    from sitcom_gym.policies.adapters import CallablePolicy
    from sitcom_gym.policies.protocol import reads_simulator

    space = env.action_space
    if name == "random":
        return RandomPolicy(space.low, space.high, seed=seed)
    if name in SHIPPED_POLICIES:
        return _vla(name, seed)
    if name.startswith("import:"):
        factory = _import_object(name)
        if imagined:
            try:
                made = factory(EnvSpaces(env, f"Proposal policy {name!r}"))
            except PrivilegedAccessError as err:
                raise ValueError(str(err)) from None
            if reads_simulator(made):
                raise ValueError(f"Proposal policy {name!r} reads the simulator's state (privileged): world-model "
                                 f"methods cannot plan with it (it would imagine from the true state).")
        else:
            made = factory(env)
        if all(callable(getattr(made, m, None)) for m in ("act", "sample", "reset")):
            if callable(getattr(made, "seed", None)):
                made.seed(seed)
            return made
        fn = made.act if callable(getattr(made, "act", None)) else made
        if not callable(fn):
            raise TypeError(f"{name!r} returned {type(made).__name__}; expected a policy or a function obs -> action.")
        # Same candidate noise the SITCOM wrapper gives callables (10% of the bounds), but seeded.
        noise = 0.1 * np.asarray(space.high, np.float32)
        noise[-1] = 0.0
        reset = getattr(made, "reset", None)
        return CallablePolicy(fn, noise_std=noise, action_low=space.low, action_high=space.high,
                              reset_fn=reset if callable(reset) else None, seed=seed, name=name)
    if is_checkpoint_path(name):
        if not Path(name).is_file():
            raise FileNotFoundError(f"No policy checkpoint at {name}.")
        return _vla(str(Path(name).resolve()), seed)
    raise ValueError(f"Unknown policy {name!r}; use one of {sorted(SHIPPED_POLICIES) + ['random']}, "
                     f"'import:module:factory' or a checkpoint path.")


# ---------------------------------------------------------------------- methods
def _greedy(policy_name: str):
    def build(spec: EpisodeSpec, env) -> Agent:
        policy = resolve_policy(policy_name, env, spec.seed)
        return Agent(env=env, act=policy.act, reset=policy.reset)

    return build


def _expert(spec: EpisodeSpec, env) -> Agent:
    from sitcom_gym.envs.expert import ScriptedExpert

    expert = ScriptedExpert(env, seed=spec.seed)
    return Agent(env=env, act=expert.act, reset=expert.reset)


def _sitcom(planner: str, reward: str, algorithm: str = "sitcom"):
    def build(spec: EpisodeSpec, env) -> Agent:
        from sitcom_gym.wrapper import SITCOM

        policy = resolve_policy(spec.policy, env, spec.seed, imagined=planner == "world_model")
        execute = "plan" if spec.execute == "plan" else int(spec.execute)
        wrapped = SITCOM(env, policy, planner=planner, num_candidates=spec.num_candidates, horizon=spec.horizon,
                         temperature=spec.temperature, reward=reward, execute=execute,
                         world_model=spec.world_model or None, rollout_temperature=spec.rollout_temperature or 0.0,
                         greedy_candidate=bool(spec.greedy_candidate),
                         algorithm=algorithm)  # reset(seed=spec.seed) reseeds the policy and the sampler
        return Agent(env=wrapped, act=None)

    return build


METHODS: dict[str, Method] = {
    "expert": Method(_expert, False, "scripted expert from privileged state (upper reference)"),
    "random": Method(_greedy("random"), False, "uniform random actions (lower reference)"),
    "base": Method(_greedy("base"), False, "base compact VLA, greedy"),
    "sft": Method(_greedy("sft"), False, "SFT compact VLA, greedy"),
    "sitcom-envsim": Method(_sitcom("envsim", "task"), True, "SITCOM, rollouts in simulator copies, task reward"),
    "sitcom-wm": Method(_sitcom("world_model", "oracle"), True,
                        "SITCOM, rollouts in the world model, oracle reward (replayed in the simulator)"),
    "sitcom-wm-learned": Method(_sitcom("world_model", "learned"), True,
                                "SITCOM, rollouts in the world model, learned reward (no simulator)"),
    "sitcom-envsim-learned": Method(_sitcom("envsim", "learned"), True,
                                    "SITCOM, rollouts in simulator copies, learned reward (no privileged state)"),
    "sitcom-cem": Method(_sitcom("envsim", "task", "cem"), True,
                         "CEM over open-loop action sequences (no policy), simulator copies, task reward; "
                         "num_candidates is the population of each of its iterations"),
    "sitcom-mppi": Method(_sitcom("envsim", "task", "mppi"), True,
                          "MPPI over open-loop action sequences (no policy), simulator copies, task reward; "
                          "num_candidates is the population of each of its iterations"),
}


TRAJOPT_METHODS = ("sitcom-cem", "sitcom-mppi")  # their num_candidates is a population per iteration


def method_plans(method: str) -> bool:
    return method in METHODS and METHODS[method].plans


def rolls_out_policy(method: str) -> bool:
    """Whether ``method`` is policy-guided SITCOM (its rollouts follow the policy), not CEM/MPPI."""
    return method_plans(method) and method not in TRAJOPT_METHODS


def check_method(method: str) -> str:
    """Validates a method name, import reference or checkpoint path; returns it."""
    if method in METHODS:
        return method
    if method.startswith("import:"):
        _import_object(method)
        return method
    if is_checkpoint_path(method):
        if not Path(method).is_file():
            raise FileNotFoundError(f"No policy checkpoint at {method} (method {method!r}).")
        return method
    raise ValueError(f"Unknown method {method!r}; use one of {sorted(METHODS)}, 'import:module:factory' "
                     f"or a checkpoint path.")


def _policy_file(name: str) -> Path | None:
    """The checkpoint file of a shipped policy name or a checkpoint path; ``None`` for anything else."""
    if name in SHIPPED_POLICIES:
        return shipped_checkpoint(SHIPPED_POLICIES[name])
    return Path(name) if is_checkpoint_path(name) else None


def model_files(spec: EpisodeSpec) -> list[Path]:
    """The checkpoint files an episode of ``spec`` loads (their contents key resumed results)."""
    files = [_policy_file(spec.method)]
    if spec.plans:
        files.append(_policy_file(spec.policy))
        if spec.method.startswith("sitcom-wm"):
            wm = spec.world_model or "finetuned"
            files.append(shipped_checkpoint(SHIPPED_WORLD_MODELS[wm]) if wm in SHIPPED_WORLD_MODELS else Path(wm))
        if spec.method in ("sitcom-wm-learned", "sitcom-envsim-learned"):
            files.append(shipped_checkpoint(SHIPPED_REWARD_RANKER))
    return [f for f in files if f is not None]


def build_agent(spec: EpisodeSpec, env) -> Agent:
    """The agent of ``spec.method`` on ``env``."""
    if spec.method in METHODS:
        return METHODS[spec.method].build(spec, env)
    return _greedy(spec.method)(spec, env)


def task_suffix(name: str) -> str:
    """Normalises a task given as id suffix, Gymnasium id or task module name to the id suffix.

    Raises:
        ValueError: an unknown task.
    """
    for suffix, (module, _) in WIDOWX_TASKS.items():
        if name in (suffix, module, f"WidowX-{suffix}-v0"):
            return suffix
    raise ValueError(f"Unknown task {name!r}; use one of {sorted(WIDOWX_TASKS)} (or their ids / module names).")
