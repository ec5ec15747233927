"""One way from what a caller names or passes to a :class:`~sitcom_gym.policies.protocol.Policy`.

The SITCOM wrapper (its ``policy`` argument) and ``sitcom-eval`` (its greedy methods and the
SITCOM methods' ``--policy``) both build their policies with :func:`make_policy`, so a name
means the same policy, with the same candidate noise, everywhere:

=============================  ==========================================================
what                           policy
=============================  ==========================================================
``"base"``, ``"sft"``          the shipped compact VLA (:func:`~.adapters.load_policy`)
``"random"``                   :class:`RandomPolicy`, uniform within the action bounds
``"import:pkg.mod:factory"``   ``factory(env)``'s policy, function or SB3 model, as below
a ``*.pt`` / file path         a compact-VLA checkpoint
a Policy object                itself (``act``, ``sample`` and ``reset``)
a Stable-Baselines3 model      :class:`~.adapters.SB3Policy` (fed ``obs["state"]`` when
                               the model's observation space is the state's)
an object with ``act``         :class:`~.adapters.CallablePolicy` of ``act`` (and ``reset``)
a function ``obs -> action``   :class:`~.adapters.CallablePolicy`
=============================  ==========================================================

A function's candidates are its action plus Gaussian noise of std 10% of the action bounds
times the temperature (:data:`CALLABLE_NOISE`), none on a WidowX gripper command (absolute:
open or closed).
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path

import numpy as np

from sitcom_gym.catalog import SHIPPED_POLICIES, shipped_checkpoint

RANDOM = "random"
POLICY_NAMES = (*sorted(SHIPPED_POLICIES), RANDOM)  # the names make_policy knows (besides import: and paths)
IMPORT_PREFIX = "import:"
CALLABLE_NOISE = 0.1  # std of a function's candidate noise at temperature 1, as a fraction of the action bound


class RandomPolicy:
    """Uniform random actions within the action bounds (a lower reference; seeded).

    Args:
        low, high: the action bounds.
        seed: seed of the generator (``None``: nondeterministic); ``env.reset(seed=...)``
            through the SITCOM wrapper reseeds it.
    """

    def __init__(self, low, high, seed: int | None = None):
        self.low, self.high = np.asarray(low, np.float32), np.asarray(high, np.float32)
        self.seed(seed)

    def seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, obs) -> np.ndarray:
        return self.rng.uniform(self.low, self.high).astype(np.float32)

    def sample(self, obs_batch, temperature: float = 1.0) -> np.ndarray:
        from .protocol import batch_size

        return self.rng.uniform(self.low, self.high, (batch_size(obs_batch), len(self.low))).astype(np.float32)

    def reset(self) -> None:
        """Stateless."""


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
            f"{self._who} read env.{name}: a policy that proposes for imagined (world-model) rollouts is given only "
            f"the env's action_space and observation_space, because a policy that reads the simulator would imagine "
            f"from the true state. Use an observation-only policy, or the simulator backend (planner='envsim', "
            f"sitcom-envsim).")


def make_policy(policy, env, *, seed: int | None = None, imagined: bool = False, reuse_loaded: bool = False,
                device: str | None = None):
    """The :class:`~sitcom_gym.policies.protocol.Policy` that ``policy`` names or is (see the module table).

    Args:
        policy: a name (``"base"``, ``"sft"``, ``"random"``), ``"import:package.module:factory"``,
            a compact-VLA checkpoint path, a Policy object, a Stable-Baselines3 model, an object
            with ``act`` or a function ``obs -> action``.
        env: the env it acts in (its spaces; ``import:`` factories are given it).
        seed: seeds what the policy samples with (``None``: leave it as built; the SITCOM wrapper
            reseeds at ``reset(seed=...)`` anything with a ``seed`` method).
        imagined: the policy proposes for imagined (world-model) rollouts: an ``import:`` factory
            is given only :class:`EnvSpaces`, and a policy that reads the simulator is refused.
        reuse_loaded: keep one loaded VLA per checkpoint file version in this process and hand
            out that same object (reseeded and reset). For callers that run one episode at a
            time in a process (``sitcom-eval``); otherwise each call loads its own.
        device: a device name (``sitcom_gym.devices``) the VLA a name or checkpoint path loads runs
            on; ``None`` leaves it on the CPU. A policy object stays where it is.

    Raises:
        ValueError: an unknown name, a bad ``import:`` reference, a policy that reads the
            simulator with ``imagined``, a checkpoint that does not match the code, or a
            ``device`` this machine does not have (the message names the available ones).
        FileNotFoundError: a checkpoint path (or shipped checkpoint) that does not exist.
        TypeError: ``policy`` is none of the accepted kinds.
    """
    if isinstance(policy, os.PathLike):
        policy = os.fspath(policy)
    if isinstance(policy, str):
        made = _from_name(policy, env, seed, imagined, reuse_loaded, device)
    else:
        made = _from_object(policy, env, seed, name=None)
    if imagined:
        from .protocol import reads_simulator

        if reads_simulator(made):
            who = policy if isinstance(policy, str) else type(made).__name__
            raise ValueError(f"Policy {who!r} reads the simulator's state (privileged), so it cannot propose for "
                             f"imagined (world-model) rollouts: it would imagine from the true state. Use an "
                             f"observation-only policy, or the simulator backend (planner='envsim', sitcom-envsim).")
    return made


def is_checkpoint_path(name: str) -> bool:
    """Whether a policy name is meant as a checkpoint file (``*.pt`` or an existing file)."""
    return name.endswith(".pt") or Path(name).is_file()


def policy_file(name: str) -> Path | None:
    """The checkpoint file of a shipped policy name or a checkpoint path; ``None`` for anything else."""
    if name in SHIPPED_POLICIES:
        return shipped_checkpoint(SHIPPED_POLICIES[name])
    return Path(name) if is_checkpoint_path(name) else None


def import_object(ref: str):
    """``"import:package.module:attr"`` -> the attribute (a callable).

    Raises:
        ValueError: a malformed reference, a module that does not import, a missing attribute.
        TypeError: the attribute is not callable.
    """
    body = ref[len(IMPORT_PREFIX):]
    module_name, sep, attr = body.partition(":")
    if not ref.startswith(IMPORT_PREFIX) or not sep or not module_name or not attr:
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


def _from_name(name: str, env, seed, imagined: bool, reuse_loaded: bool, device: str | None):
    if name == RANDOM:
        space = env.action_space
        return RandomPolicy(space.low, space.high, seed=seed)
    if name in SHIPPED_POLICIES:
        return _load_vla(name, seed, reuse_loaded, device)
    if name.startswith(IMPORT_PREFIX):
        factory = import_object(name)
        if imagined:
            try:
                made = factory(EnvSpaces(env, f"Proposal policy {name!r}"))
            except PrivilegedAccessError as err:
                raise ValueError(str(err)) from None
        else:
            made = factory(env)
        return _from_object(made, env, seed, name=name)
    if is_checkpoint_path(name):
        if not Path(name).is_file():
            raise FileNotFoundError(f"No policy checkpoint at {name}.")
        return _load_vla(str(Path(name).resolve()), seed, reuse_loaded, device)
    raise ValueError(f"Unknown policy {name!r}; use one of {list(POLICY_NAMES)}, 'import:package.module:factory' "
                     f"or a checkpoint path.")


def _from_object(obj, env, seed, name: str | None):
    """A Policy from a Policy object, an SB3 model, an object with ``act`` or a function."""
    import gymnasium as gym

    from . import adapters

    if all(callable(getattr(obj, m, None)) for m in ("act", "sample", "reset")):
        if seed is not None and callable(getattr(obj, "seed", None)):
            obj.seed(seed)
        return obj
    if callable(getattr(obj, "predict", None)):  # a Stable-Baselines3 model
        model_space, env_space = getattr(obj, "observation_space", None), env.observation_space
        takes_state = (isinstance(model_space, gym.spaces.Box) and isinstance(env_space, gym.spaces.Dict)
                       and "state" in env_space.spaces and model_space.shape == env_space["state"].shape)
        return adapters.SB3Policy(obj, obs_transform=_state_of if takes_state else None, name=name)
    fn = obj.act if callable(getattr(obj, "act", None)) else obj
    if not callable(fn):
        what = f"{name!r} returned {type(obj).__name__}" if name else f"got {type(obj).__name__}"
        raise TypeError(f"A policy must be a Policy (act/sample/reset), a policy name such as 'sft', "
                        f"'import:package.module:factory', a checkpoint path, a Stable-Baselines3 model, an object "
                        f"with act(obs) or a function obs -> action; {what}.")
    from sitcom_gym.envs import is_widowx

    space = env.action_space
    noise = CALLABLE_NOISE * np.asarray(space.high, np.float32).reshape(-1)
    if is_widowx(env):
        noise[-1] = 0.0
    reset = getattr(obj, "reset", None)
    return adapters.CallablePolicy(fn, noise_std=noise, action_low=space.low, action_high=space.high,
                                   action_dim=noise.size, reset_fn=reset if callable(reset) else None, seed=seed,
                                   name=name)


def _state_of(obs_batch):
    return obs_batch["state"]


_LOADED: dict[tuple, object] = {}  # reuse_loaded: one network per checkpoint file version and process


def _load_vla(name_or_path: str, seed, reuse_loaded: bool, device: str | None = None):
    """A shipped/checkpoint VLA seeded with ``seed`` on ``device`` (``None``: as loaded, the CPU); with
    ``reuse_loaded``, loaded once per file version."""
    from .adapters import load_policy

    if device is not None:
        from sitcom_gym.devices import resolve_device

        device = resolve_device(device)  # before loading: a missing device fails fast
    if not reuse_loaded:
        policy = load_policy(name_or_path, seed=seed)
        return policy if device is None else policy.to(device)
    path = policy_file(name_or_path) or Path(name_or_path)
    try:
        stat = path.stat()
        key = (str(name_or_path), stat.st_mtime_ns, stat.st_size)
    except OSError:
        key = (str(name_or_path), None, None)  # load_policy raises the clear error
    if key not in _LOADED:
        for stale in [k for k in _LOADED if k[0] == key[0]]:
            del _LOADED[stale]
        _LOADED[key] = load_policy(name_or_path)
    policy = _LOADED[key]
    policy.seed(seed)
    policy.reset()
    return policy if device is None else policy.to(device)
