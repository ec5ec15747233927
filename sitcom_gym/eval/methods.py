"""What an evaluation can run: one table of methods, each a small factory.

A method turns an :class:`EpisodeSpec` and a fresh env into an :class:`Agent`: the env to
step and either a greedy ``act(obs)`` or ``None`` when the env plans by itself (the SITCOM
wrapper's ``step(None)``). Besides the names in :data:`METHODS`, a method can be

- ``import:package.module:factory`` — ``factory(env)`` returns a policy (an object with
  ``act``, or a function ``obs -> action``), run greedily;
- a compact-VLA checkpoint path (``*.pt``), run greedily.

Every policy, greedy or proposing for the SITCOM methods (``spec.policy``: also the names
``base``/``sft``/``random``), is built by :func:`~sitcom_gym.policies.factory.make_policy`, the
factory the SITCOM wrapper uses, so a policy name means the same here and in
``SITCOM(env, policy)``. For the world-model methods an ``import:`` factory is given only the
env's spaces (:class:`~sitcom_gym.policies.factory.EnvSpaces`), not the env: a proposer that
read the simulator would imagine from the true state, so one that tries is refused. Each SITCOM
method is the wrapper with the arguments in its :attr:`Method.wrapper`.

Everything an episode does is a function of its spec: env reset, policy sampling and the
wrapper's first-action draws are all seeded with ``spec.seed``, so an episode gives the
same result in any process (serially or on Ray).
"""

from __future__ import annotations

import dataclasses
import hashlib
import re
from pathlib import Path
from typing import Callable

import numpy as np

from sitcom_gym.catalog import SHIPPED_REWARD_RANKER, SHIPPED_WORLD_MODELS, shipped_checkpoint
from sitcom_gym.policies.factory import IMPORT_PREFIX, import_object, is_checkpoint_path, make_policy, policy_file
from sitcom_gym.registration import WIDOWX_TASKS

DOMAINS = ("sim", "bridge")


@dataclasses.dataclass(frozen=True)
class EpisodeSpec:
    """Everything one evaluation episode depends on (it travels to Ray workers as a dict).

    Planning fields (``policy``, ``num_candidates``, ``horizon``, ``temperature``,
    ``execute``, ``world_model``, ``rollout_temperature``, ``greedy_candidate``) are ``None``
    for methods that do not plan (the last two also for the policy-free ones).

    ``device`` is where the models run (``sitcom_gym.devices`` names). Another device can give
    other floating-point results, so a non-CPU device is part of the cell and of the stored spec;
    the CPU, the default, is left out of both (results stored before the option still match).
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
    device: str = "cpu"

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
        cell = {k: getattr(self, k) for k in ("task", "method", "domain", "image_size", "policy", "num_candidates",
                                              "horizon", "temperature", "execute", "world_model",
                                              "rollout_temperature", "greedy_candidate")}
        return cell if self.device == "cpu" else {**cell, "device": self.device}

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
        if self.device != "cpu":
            parts.append(f"dev-{self.device.replace(':', '')}")  # cuda:1 -> dev-cuda1
        slug = re.sub(r"[^A-Za-z0-9._-]+", "_", "__".join(parts))
        if len(slug) > 100 or slug != "__".join(parts):
            digest = hashlib.sha1("__".join(parts).encode()).hexdigest()[:8]
            slug = f"{slug[:90]}-{digest}"
        return slug

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["video_decisions"] = list(self.video_decisions)
        if self.device == "cpu":
            del d["device"]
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
    """One evaluation method.

    Attributes:
        build: ``(spec, env) -> Agent``.
        plans: whether it plans (its spec carries the planning fields).
        help: one line for ``--help``.
        wrapper: for the SITCOM methods, the :class:`~sitcom_gym.wrapper.SITCOM` arguments that
            define it (``planner``, ``reward``, ``algorithm``): the method is the wrapper with
            these arguments, the spec's planning fields and ``--policy``.
    """

    build: Callable[[EpisodeSpec, object], Agent]
    plans: bool
    help: str
    wrapper: dict | None = None


# ---------------------------------------------------------------------- methods
def _greedy(policy_name: str):
    def build(spec: EpisodeSpec, env) -> Agent:
        policy = make_policy(policy_name, env, seed=spec.seed, reuse_loaded=True, device=spec.device)
        return Agent(env=env, act=policy.act, reset=policy.reset)

    return build


def _expert(spec: EpisodeSpec, env) -> Agent:
    from sitcom_gym.envs.expert import ScriptedExpert

    expert = ScriptedExpert(env, seed=spec.seed)
    return Agent(env=env, act=expert.act, reset=expert.reset)


def _sitcom(spec: EpisodeSpec, env) -> Agent:
    from sitcom_gym.wrapper import SITCOM

    wrapper = METHODS[spec.method].wrapper
    policy = make_policy(spec.policy, env, seed=spec.seed, imagined=wrapper["planner"] == "world_model",
                         reuse_loaded=True, device=spec.device)
    execute = "plan" if spec.execute == "plan" else int(spec.execute)
    wrapped = SITCOM(env, policy, num_candidates=spec.num_candidates, horizon=spec.horizon,
                     temperature=spec.temperature, execute=execute, world_model=spec.world_model or None,
                     rollout_temperature=spec.rollout_temperature or 0.0, greedy_candidate=bool(spec.greedy_candidate),
                     device=spec.device, **wrapper)  # reset(seed=spec.seed) reseeds the policy and the sampler
    return Agent(env=wrapped, act=None)


def _planning(help: str, **wrapper) -> Method:
    return Method(_sitcom, True, help, wrapper)


METHODS: dict[str, Method] = {
    "expert": Method(_expert, False, "scripted expert from privileged state (upper reference)"),
    "random": Method(_greedy("random"), False, "uniform random actions (lower reference)"),
    "base": Method(_greedy("base"), False, "base compact VLA, greedy"),
    "sft": Method(_greedy("sft"), False, "SFT compact VLA (DAgger), greedy"),
    "sitcom-envsim": _planning("SITCOM, rollouts in simulator copies, task reward",
                               planner="envsim", reward="task", algorithm="sitcom"),
    "sitcom-wm": _planning("SITCOM, rollouts in the world model, oracle reward (replayed in the simulator)",
                           planner="world_model", reward="oracle", algorithm="sitcom"),
    "sitcom-wm-learned": _planning("SITCOM, rollouts in the world model, learned reward (no simulator)",
                                   planner="world_model", reward="learned", algorithm="sitcom"),
    "sitcom-envsim-learned": _planning("SITCOM, rollouts in simulator copies, learned reward (no privileged state)",
                                       planner="envsim", reward="learned", algorithm="sitcom"),
    "sitcom-cem": _planning("CEM over open-loop action sequences (no policy), simulator copies, task reward; "
                            "num_candidates is the population of each of its iterations",
                            planner="envsim", reward="task", algorithm="cem"),
    "sitcom-mppi": _planning("MPPI over open-loop action sequences (no policy), simulator copies, task reward; "
                             "num_candidates is the population of each of its iterations",
                             planner="envsim", reward="task", algorithm="mppi"),
}


# Their num_candidates is a population per iteration.
TRAJOPT_METHODS = tuple(name for name, m in METHODS.items() if m.wrapper and m.wrapper["algorithm"] != "sitcom")


def method_plans(method: str) -> bool:
    return method in METHODS and METHODS[method].plans


def default_proposal_policy(method: str) -> str:
    """The shipped policy a planning method proposes with when ``--policy`` is not given: its backend's default."""
    from sitcom_gym.catalog import DEFAULT_PROPOSAL_POLICY

    return DEFAULT_PROPOSAL_POLICY[METHODS[method].wrapper["planner"]]


def rolls_out_policy(method: str) -> bool:
    """Whether ``method`` is policy-guided SITCOM (its rollouts follow the policy), not CEM/MPPI."""
    return method_plans(method) and method not in TRAJOPT_METHODS


def check_method(method: str) -> str:
    """Validates a method name, import reference or checkpoint path; returns it."""
    if method in METHODS:
        return method
    if method.startswith(IMPORT_PREFIX):
        import_object(method)
        return method
    if is_checkpoint_path(method):
        if not Path(method).is_file():
            raise FileNotFoundError(f"No policy checkpoint at {method} (method {method!r}).")
        return method
    raise ValueError(f"Unknown method {method!r}; use one of {sorted(METHODS)}, 'import:module:factory' "
                     f"or a checkpoint path.")


def model_files(spec: EpisodeSpec) -> list[Path]:
    """The checkpoint files an episode of ``spec`` loads (their contents key resumed results)."""
    files = [policy_file(spec.method)]
    if spec.plans:
        files.append(policy_file(spec.policy))
        wrapper = METHODS[spec.method].wrapper
        if wrapper["planner"] == "world_model":
            wm = spec.world_model or "finetuned"
            files.append(shipped_checkpoint(SHIPPED_WORLD_MODELS[wm]) if wm in SHIPPED_WORLD_MODELS else Path(wm))
        if wrapper["reward"] == "learned":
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
