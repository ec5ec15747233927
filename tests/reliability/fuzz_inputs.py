"""Fuzzed bad input: every case must end in a clear error naming the bad value, or in a sane result.

Families (each a generator of random cases from a seeded ``numpy`` RNG):

* ``env_action``   actions of wrong shape, dtype, NaN/inf, huge values, to ``env.step``;
* ``gym_make``     wrong kwargs for every registered ``WidowX-*`` / ``SITCOM-*`` id;
* ``yaml_config``  malformed YAML / wrong types through ``trainers.common.parse_config``
                   for every trainer's config dataclass;
* ``checkpoint``   truncated / bit-flipped / foreign checkpoint files, through every loader;
* ``episode``      truncated / bit-flipped / foreign episode files through ``read_episode``;
* ``policy_obs``   observation batches of the wrong image size, dtype, missing keys, NaN
                   state for the compact VLA policy;
* ``world_model``  the same for the dynamics model and its TorchRL ``WorldModelEnv``;
* ``wrapper``      bad SITCOM constructor arguments and ``step`` actions.

A case is *handled* when it raises ``ValueError``/``TypeError``/``FileNotFoundError``
(or gymnasium's wrapping of them) whose message names the bad value or field, leaves the
env's simulator state untouched, and writes nothing half-way; or, for inputs that are
legal (e.g. huge actions, which are clipped), when the result is finite and in bounds.
Anything else (another exception, a silent NaN, a changed state) is *unhandled*. Each
family runs in its own subprocess, so a segfault or hang counts against it instead of
stopping the run.

    python tests/reliability/fuzz_inputs.py [--cases 200] [--families env_action ...] [--seed 0]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np

ERRORS = (ValueError, TypeError, FileNotFoundError)


@dataclasses.dataclass
class Case:
    """One fuzz input: ``run()`` either raises or returns a result that ``accept`` judges.

    Attributes:
        desc: what the input is (printed for unhandled cases).
        run: performs the call under test.
        needles: for an error, at least one must appear in its message (case-insensitive).
        accept: for a legal input, ``accept(result)`` returns ``None`` when the result is sane,
            else why not. ``None``: the input is illegal and must raise.
        after: checked after an error (e.g. the sim state is unchanged); returns why not or ``None``.
    """

    desc: str
    run: Callable[[], object]
    needles: tuple[str, ...] = ()
    accept: Callable[[object], str | None] | None = None
    after: Callable[[], str | None] | None = None


def judge(case: Case) -> str | None:
    """``None`` when ``case`` is handled, else a one-line reason."""
    try:
        result = case.run()
    except ERRORS as err:
        if case.accept is not None and not case.needles:
            return f"legal input raised {type(err).__name__}: {err}"
        message = _message(err).lower()
        if case.needles and not any(n.lower() in message for n in case.needles):
            return f"{type(err).__name__} does not name the bad value (wanted one of {case.needles}): {message[:300]}"
        return case.after() if case.after else None
    except Exception as err:  # noqa: BLE001 - that is the point: any other type is a finding
        return f"unexpected {type(err).__name__}: {_message(err)[:300]}"
    if case.accept is None:
        return f"accepted bad input silently (returned {type(result).__name__})"
    return case.accept(result)


def _message(err: BaseException) -> str:
    parts = [str(err)]
    while err.__cause__ is not None:  # gymnasium re-raises constructor errors with a cause
        err = err.__cause__
        parts.append(str(err))
    return " | ".join(parts)


def _pick(rng, items):
    return items[int(rng.integers(len(items)))]


# ---------------------------------------------------------------------- env actions
def env_action_cases(rng, count: int):
    import gymnasium as gym

    import sitcom_gym  # noqa: F401
    from sitcom_gym.envs.base import ACTION_HIGH, ACTION_LOW
    from sitcom_gym.envs.scene import WORKSPACE_HIGH, WORKSPACE_LOW

    env = gym.make("WidowX-PutCarrotOnPlate-v0", image_size=32)
    env.reset(seed=int(rng.integers(1000)))
    base = env.unwrapped

    def bad_action():
        kind = int(rng.integers(9))
        good = rng.uniform(ACTION_LOW, ACTION_HIGH).astype(np.float32)
        if kind == 0:
            shape = _pick(rng, [(), (6,), (8,), (7, 1), (1, 7), (2, 7), (0,), (49,)])
            return rng.normal(size=shape).astype(np.float32), ("shape",)
        if kind == 1:
            arr = good.astype(np.float64)
            arr[rng.integers(7)] = _pick(rng, [np.nan, np.inf, -np.inf])
            return arr, ("nan", "inf")
        if kind == 2:
            return np.array([str(v) for v in good]), ("dtype", "numeric")
        if kind == 3:
            return good.astype(np.complex64), ("dtype", "numeric")
        if kind == 4:
            return np.ones(7, bool), ("dtype", "numeric")
        if kind == 5:
            return _pick(rng, [None, "forward", {"dx": 0.1}, object()]), ("dtype", "numeric", "shape")
        if kind == 6:
            return [0.0] * _pick(rng, [0, 1, 3, 6, 8, 12]), ("shape",)
        if kind == 7:
            arr = np.full(7, np.nan, np.float16)
            return arr, ("nan", "inf")
        # legal: huge or integer values are clipped into the bounds
        scale = 10.0 ** rng.uniform(0, 300)
        arr = rng.normal(size=7) * scale
        return (arr.astype(np.int64) if rng.random() < 0.2 and scale < 1e15 else arr), None

    def physics_ok(result):
        obs, reward, terminated, truncated, info = result
        state = base.get_sim_state()
        if not (np.all(np.isfinite(obs["state"])) and np.isfinite(reward) and np.all(np.isfinite(state.physics))):
            return "non-finite physics after a clipped huge action"
        target, _, gripper = base.controller_target()
        if np.any(target < WORKSPACE_LOW - 1e-9) or np.any(target > WORKSPACE_HIGH + 1e-9) or abs(gripper) > 1:
            return f"controller target left the workspace: {target}, gripper {gripper}"
        if truncated or terminated:
            env.reset(seed=int(rng.integers(1000)))
        return None

    for _ in range(count):
        action, needles = bad_action()
        before = base.get_sim_state()

        def unchanged(before=before):
            return None if base.get_sim_state().equals(before) else "a rejected action changed the sim state"

        yield Case(f"env.step({action!r:.120})", lambda a=action: env.step(a), needles or (),
                   accept=physics_ok if needles is None else None, after=unchanged)
    env.close()


# ---------------------------------------------------------------------- gym.make kwargs
def gym_make_cases(rng, count: int):
    import gymnasium as gym

    import sitcom_gym  # noqa: F401

    ids = sorted(i for i in gym.registry if i.startswith(("WidowX-", "SITCOM-", "DMC-")))

    def zero_policy(obs):
        return np.zeros(7, np.float32)

    env_bad = [
        ("task", ["nope", 5, None, "", "put_carrot_on_plate "]),
        ("domain", ["mars", None, 3, "SIM", ""]),
        ("image_size", [0, -64, 15, 10**6, 64.0, "64", None, (64,), (64, 64, 3), [64, 64.5], b"ab", True]),
        ("terminate_on_success", ["no", "false", 2, None, [True]]),
        ("shadows", ["x", 3, None]),
        # gym.make reads render_mode itself (a non-string crashes inside gymnasium, before our code).
        ("render_mode", ["rgb", "depth", "RGB_ARRAY"]),
        ("no_such_kwarg", [1]),
    ]
    sitcom_bad = [
        ("num_candidates", [0, -3, 2.5, "5", None, True]),
        ("horizon", [0, -1, 1.5, "10", None, False]),
        ("temperature", [-1.0, float("nan"), float("inf"), "hot", None]),
        ("execute", ["all", 0, -2, 1.5, None, True]),
        ("planner", ["mcts", 3, None]),
        ("algorithm", ["ilqr", 3, None]),
        ("policy", [5, None, "no_such_policy", "/no/such/checkpoint.pt"]),
        ("reward", ["vibes", 3]),
        ("workers", [-1, 1.5, "2"]),
        ("task_max_steps", [0, -5, "60", 1.5]),
    ]
    dmc_bad = [
        ("domain", ["nope", 3, None, "Reacher"]),
        ("task", ["fly", None, 2]),
        ("render_mode", ["rgb", "depth"]),  # "human" is legal: gym.make adds HumanRendering
        ("no_such_kwarg", [1]),
    ]
    for _ in range(count):
        env_id = _pick(rng, ids)
        is_sitcom = env_id.startswith("SITCOM-")
        table = dmc_bad if env_id.startswith("DMC-") else env_bad[1:] + sitcom_bad if is_sitcom else env_bad
        key, values = _pick(rng, table)
        if is_sitcom and key == "task":
            continue
        value = _pick(rng, values)
        kwargs = {key: value}
        if is_sitcom and key != "policy":
            kwargs["policy"] = zero_policy
        needles = (key, repr(value))
        if key == "policy" and isinstance(value, str):
            needles = ("policy", value)

        def make(env_id=env_id, kwargs=kwargs):
            env = gym.make(env_id, **kwargs)
            env.close()
            return env

        yield Case(f"gym.make({env_id!r}, {kwargs!r:.150})", make, needles)


# ---------------------------------------------------------------------- YAML configs
def _trainer_configs():
    from sitcom_gym.trainers.collect import CollectConfig

    configs = [CollectConfig]
    for module, name in (("vla_sft", "VLASFTConfig"), ("dynamics", "DynamicsTrainConfig"),
                         ("reward_model", "RewardTrainConfig")):
        try:
            mod = __import__(f"sitcom_gym.trainers.{module}", fromlist=[name])
            configs.append(getattr(mod, name))
        except (ImportError, AttributeError):
            pass
    return configs


def yaml_config_cases(rng, count: int, workdir: Path):
    from sitcom_gym.trainers.common import parse_config

    configs = _trainer_configs()
    malformed = ["key: [1, 2", "a: b: c", "\t- x\n  y: :", "{{{{", "- - - [", "a: 'unterminated", "? ? ?\n: :",
                 "%YAML 9.9\n---\na: 1", "a: !!python/object/apply:os.system ['echo hacked']",
                 "a: &x [*x]", "x: &a 1\ny: *a"]
    for _ in range(count):
        cls = _pick(rng, configs)
        fields = {f.name: f for f in dataclasses.fields(cls)}
        kind = int(rng.integers(8))
        argv_extra: list[str] = []
        if kind == 0:
            text, needles = _pick(rng, malformed), ("yaml", "alias")
        elif kind == 1:
            text, needles = _pick(rng, ["- 1\n- 2", "42", "just a string", "[a, b]"]), ("mapping",)
        elif kind == 2:
            text, needles = "no_such_field_xyz: 3\n", ("no_such_field_xyz",)
        elif kind == 3:
            name = _pick(rng, sorted(fields))
            bad = _pick(rng, ["[1, 2]", "{a: 1}", "[[[]]]", "{}"])
            text, needles = f"{name}: {bad}\n", (name,)
            if fields[name].type in ("tuple[str, ...]", "list[str]"):
                text = f"{name}: {{a: 1}}\n"
            elif name == "model":  # a nested config: a mapping is its type, so {} is legal
                text = f"{name}: {_pick(rng, ['[1, 2]', '{a: 1}', '7', '{d_model: wide}'])}\n"
        elif kind == 4:
            numeric = [n for n, f in fields.items() if f.type in ("int", "float")]
            name = _pick(rng, numeric)
            bad = _pick(rng, ["abc", "'12x'", "[1]", "true", "1.5" if fields[name].type == "int" else "'x'"])
            text, needles = f"{name}: {bad}\n", (name,)
        elif kind == 5:
            text, needles = bytes(rng.integers(0, 256, int(rng.integers(1, 200)), dtype=np.uint8)), \
                ("yaml", "utf-8", "mapping", "alias", "unknown")
        elif kind == 6:
            numeric = [n for n, f in fields.items() if f.type in ("int", "float")]
            name = _pick(rng, numeric)
            text, argv_extra = "", [f"--{name.replace('_', '-')}", _pick(rng, ["abc", "1e", "--", "nan?"])]
            needles = (name,)
        else:
            path = workdir / f"missing_{rng.integers(1 << 30)}.yaml"
            yield Case(f"{cls.__name__} --config {path}", lambda p=path, c=cls: parse_config(c, ["--config", str(p)]),
                       (str(path),))
            continue
        path = workdir / f"cfg_{rng.integers(1 << 30)}.yaml"
        (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)

        def parse(c=cls, p=path, extra=tuple(argv_extra)):
            # argparse answers a malformed command line with usage + exit status 2: that is handled
            # when the message names the argument.
            import contextlib
            import io

            stderr = io.StringIO()
            try:
                with contextlib.redirect_stderr(stderr):
                    return parse_config(c, ["--config", str(p), *extra])
            except SystemExit as exit_:
                raise ValueError(f"command line rejected (exit {exit_.code}): {stderr.getvalue()}") from None

        yield Case(f"{cls.__name__} <- {text!r:.120} {argv_extra}", parse, needles)


# ---------------------------------------------------------------------- damaged files
def damage(raw: bytes, rng) -> tuple[bytes, str]:
    """Truncates, bit-flips, zero-fills a block, or replaces the file with garbage."""
    kind = int(rng.integers(5))
    if kind == 0:
        cut = int(rng.integers(0, len(raw)))
        return raw[:cut], f"truncated to {cut}/{len(raw)} bytes"
    if kind == 1:
        b = bytearray(raw)
        flips = int(rng.integers(1, 4))
        for _ in range(flips):
            b[int(rng.integers(len(b)))] ^= 1 << int(rng.integers(8))
        return bytes(b), f"{flips} bit(s) flipped"
    if kind == 2:
        b = bytearray(raw)
        start = int(rng.integers(len(b)))
        n = int(rng.integers(1, 512))
        b[start:start + n] = bytes(len(b[start:start + n]))
        return bytes(b), f"{n} bytes zeroed at {start}"
    if kind == 3:
        return bytes(rng.integers(0, 256, int(rng.integers(0, 4096)), dtype=np.uint8)), "random garbage"
    return b"", "empty file"


def _tiny_vla():
    """A small randomly initialised compact VLA (32 px): input checks do not need trained weights."""
    import torch

    from sitcom_gym.envs.base import ACTION_HIGH, ACTION_LOW
    from sitcom_gym.policies.tokenizer import ActionTokenizer, WordTokenizer
    from sitcom_gym.policies.vla import CompactVLA, VLAConfig, VLAPolicy

    torch.manual_seed(0)
    config = VLAConfig(image_size=32, patch_size=8, d_model=32, depth=1, heads=2, mlp_ratio=2, vocab_size=32,
                       max_words=8, num_bins=16)
    words = WordTokenizer.build(["put carrot on plate"], max_length=8)
    return VLAPolicy(CompactVLA(config), ActionTokenizer(ACTION_LOW, ACTION_HIGH, 16), words, seed=0)


def _tiny_dynamics():
    import torch

    from sitcom_gym.world_model import PatchDynamicsModel, PatchTransformerConfig

    torch.manual_seed(0)
    return PatchDynamicsModel(PatchTransformerConfig(image_size=32, patch_size=8, dim=32, heads=2, encoder_layers=1,
                                                     decoder_layers=1, mlp_ratio=2))


def checkpoint_cases(rng, count: int, workdir: Path):
    import torch

    from sitcom_gym.trainers.common import load_checkpoint, save_checkpoint

    loaders = []
    toy = {"kind": "toy", "step": 7, "model": {"w": torch.randn(16, 16), "b": torch.randn(16)},
           "rng": np.random.default_rng(1).bit_generator.state}
    good = save_checkpoint(workdir / "toy.pt", toy)

    def same_toy(state):
        ok = state.keys() == toy.keys() and state["step"] == 7 and state["rng"] == toy["rng"] and all(
            torch.equal(state["model"][k], toy["model"][k]) for k in toy["model"])
        return None if ok else "a damaged checkpoint loaded with different contents"

    loaders.append(("load_checkpoint", good, lambda p: load_checkpoint(p, expected_kind="toy"), same_toy))
    try:
        from sitcom_gym.world_model import PatchDynamicsModel

        model = _tiny_dynamics()
        path = save_checkpoint(workdir / "dyn.pt", model.checkpoint_state())
        ref = {k: v.clone() for k, v in model.state_dict().items()}

        def same_dyn(m):
            ok = all(torch.equal(v, ref[k]) for k, v in m.state_dict().items())
            return None if ok else "a damaged dynamics checkpoint loaded with different weights"

        loaders.append(("PatchDynamicsModel.from_checkpoint", path, PatchDynamicsModel.from_checkpoint, same_dyn))
    except ImportError:
        pass
    try:
        from sitcom_gym.policies.vla import VLAPolicy

        policy = _tiny_vla()
        path = policy.save(workdir / "vla.pt")
        ref_vla = {k: v.clone() for k, v in policy.model.state_dict().items()}

        def same_vla(p):
            ok = all(torch.equal(v, ref_vla[k]) for k, v in p.model.state_dict().items())
            return None if ok else "a damaged VLA checkpoint loaded with different weights"

        loaders.append(("VLAPolicy.load", path, VLAPolicy.load, same_vla))
    except (ImportError, AttributeError, TypeError):
        pass
    try:
        from sitcom_gym.planning.reward_model import RewardModel, RewardModelConfig, load_reward_model

        torch.manual_seed(0)
        reward_model = RewardModel(RewardModelConfig(image_size=32, channels=4, hidden=16))
        path = save_checkpoint(workdir / "reward.pt", reward_model.checkpoint_state())
        ref_reward = {k: v.clone() for k, v in reward_model.state_dict().items()}

        def same_reward(m):
            ok = all(torch.equal(v, ref_reward[k]) for k, v in m.state_dict().items())
            return None if ok else "a damaged reward-model checkpoint loaded with different weights"

        loaders.append(("load_reward_model", path, load_reward_model, same_reward))
    except (ImportError, TypeError):
        pass

    for i in range(count):
        name, source, load, same = _pick(rng, loaders)
        kind = int(rng.integers(10))
        if kind == 0:
            path = workdir / f"missing_{i}.pt"
            yield Case(f"{name}({path})", lambda p=path, f=load: f(p), (str(path), "no ", "missing"))
            continue
        if kind == 1 and name != "load_checkpoint":  # another loader's valid checkpoint: wrong kind
            other = _pick(rng, [src for n, src, _, _ in loaders if n != name])
            yield Case(f"{name}(<{other.name}>)", lambda p=other, f=load: f(p), ("kind", "expected", "lacks"))
            continue
        data, how = damage(source.read_bytes(), rng)
        path = workdir / f"damaged_{i}.pt"
        path.write_bytes(data)
        yield Case(f"{name}({source.name} {how})", lambda p=path, f=load: f(p), ("corrupt", "truncat", str(path)),
                   accept=same)


def episode_cases(rng, count: int, workdir: Path):
    import h5py

    from sitcom_gym.data.episodes import FLAGS, Episode, read_episode, write_episode

    t = 6
    ep = Episode(images=rng.integers(0, 255, (t + 1, 16, 16, 3), dtype=np.uint8),
                 states=rng.normal(size=(t + 1, 7)).astype(np.float32), actions=rng.normal(size=(t, 7)).astype(np.float32),
                 rewards=rng.normal(size=t).astype(np.float32), reward_terms={"reach": rng.normal(size=t).astype(np.float32)},
                 flags={k: rng.random(t) < 0.5 for k in FLAGS}, instruction="put carrot on plate", meta={"seed": 3})
    source = write_episode(workdir / "episode.hdf5", ep)
    foreign = workdir / "foreign.hdf5"
    with h5py.File(foreign, "w") as f:
        f.create_dataset("data/demo_0/actions", data=np.zeros((3, 7)))

    def same(e):
        ok = (np.array_equal(e.images, ep.images) and np.array_equal(e.states, ep.states)
              and np.array_equal(e.actions, ep.actions) and np.array_equal(e.rewards, ep.rewards)
              and e.instruction == ep.instruction and e.meta == ep.meta and e.flags.keys() == ep.flags.keys()
              and all(np.array_equal(e.flags[k], ep.flags[k]) for k in ep.flags)
              and e.reward_terms.keys() == ep.reward_terms.keys()
              and all(np.array_equal(e.reward_terms[k], ep.reward_terms[k]) for k in ep.reward_terms))
        return None if ok else "a damaged episode file read back with different contents"

    for i in range(count):
        kind = int(rng.integers(12))
        if kind == 0:
            path = workdir / f"missing_{i}.hdf5"
            yield Case(f"read_episode({path})", lambda p=path: read_episode(p), (str(path),))
        elif kind == 1:
            yield Case("read_episode(<foreign HDF5 layout>)", lambda: read_episode(foreign), (str(foreign),))
        elif kind == 2:
            yield Case("read_episode(<a directory>)", lambda: read_episode(workdir), (str(workdir),))
        elif kind == 3:  # writing a malformed episode must fail before anything lands at the target
            bad, needles = _bad_episode(ep, rng)
            target = workdir / f"written_{i}.hdf5"

            def nothing_written(target=target):
                return f"{target.name} exists after a failed write" if target.exists() else None

            yield Case(f"write_episode({needles[0]})", lambda b=bad, t=target: write_episode(t, b), needles,
                       after=nothing_written)
        else:
            data, how = damage(source.read_bytes(), rng)
            path = workdir / f"damaged_{i}.hdf5"
            path.write_bytes(data)
            yield Case(f"read_episode(episode {how})", lambda p=path: read_episode(p), (str(path),), accept=same)


def _bad_episode(ep, rng):
    """A copy of ``ep`` with one field malformed, and words its error must contain."""
    import dataclasses as dc

    kind = int(rng.integers(5))
    if kind == 0:
        return dc.replace(ep, images=ep.images.astype(np.float32)), ("images", "uint8")
    if kind == 1:
        return dc.replace(ep, states=ep.states[:-1]), ("states",)
    if kind == 2:
        return dc.replace(ep, rewards=np.zeros(len(ep) + 2, np.float32)), ("rewards",)
    if kind == 3:
        return dc.replace(ep, flags=dict(ep.flags, is_success=np.zeros(1, bool))), ("flags/is_success",)
    return dc.replace(ep, meta={"seed": object()}), ("object", "serializable")


# ---------------------------------------------------------------------- observations for models
def _bad_observation(rng, n: int, size: int):
    """A batch of ``n`` observations with one thing wrong, and words the error must contain."""
    good = {"image": rng.integers(0, 255, (n, size, size, 3), dtype=np.uint8),
            "state": rng.normal(size=(n, 7)).astype(np.float32), "instruction": ["put carrot on plate"] * n}
    obs = dict(good)
    kind = int(rng.integers(8))
    if kind == 0:
        other = _pick(rng, [size // 2, size * 2, size + 1])
        obs["image"] = rng.integers(0, 255, (n, other, other, 3), dtype=np.uint8)
        return obs, ("image", "frame", "shape", str(other))
    if kind == 1:
        obs["image"] = good["image"].astype(_pick(rng, [np.float32, np.float64, np.int64, np.uint16]))
        return obs, ("uint8", "dtype")
    if kind == 2:
        del obs[_pick(rng, ["image", "state"])]
        return obs, ("image", "state", "frame")
    if kind == 3:
        obs["state"] = rng.normal(size=_pick(rng, [(n, 6), (n, 8), (n,)])).astype(np.float32)
        return obs, ("state",)
    if kind == 4:
        state = good["state"].copy()
        state[:, rng.integers(7)] = _pick(rng, [np.nan, np.inf, -np.inf])
        obs["state"] = state
        return obs, ("nan", "inf", "finite", "state")
    if kind == 5:
        obs["image"] = good["image"][..., :_pick(rng, [1, 2])]
        return obs, ("image", "frame", "shape")
    if kind == 6 and n > 1:
        obs["image"] = good["image"][0]  # unbatched image in a batch
        return obs, ("image", "frame", "shape", "batch")
    obs["image"] = good["image"][:, None]  # an extra axis
    return obs, ("image", "frame", "shape")


def policy_obs_cases(rng, count: int):
    policy = _tiny_vla()
    size = policy.model.config.image_size
    for _ in range(count):
        n = int(rng.integers(1, 5))
        obs, needles = _bad_observation(rng, n, size)
        desc = {k: (np.asarray(v).shape, np.asarray(v).dtype) for k, v in obs.items()}
        if rng.random() < 0.5:
            yield Case(f"VLAPolicy.sample({desc})", lambda o=obs: policy.sample(o, temperature=1.0), needles)
        else:
            single = {k: (v[0] if isinstance(v, list) else np.asarray(v)[0]) for k, v in obs.items()}
            yield Case(f"VLAPolicy.act(first of {desc})", lambda o=single: policy.act(o), needles)


def world_model_cases(rng, count: int):
    import torch
    from tensordict import TensorDict

    from sitcom_gym.world_model.env import WorldModelEnv

    model = _tiny_dynamics()
    env = WorldModelEnv(model)
    size = model.image_size
    for _ in range(count):
        n = int(rng.integers(1, 4))
        which = int(rng.integers(3))
        if which == 0:
            obs, needles = _bad_observation(rng, n, size)
            action = rng.normal(size=(n, 7)).astype(np.float32) * 0.05
            if rng.random() < 0.3:
                obs = {"image": rng.integers(0, 255, (n, size, size, 3), dtype=np.uint8),
                       "state": rng.normal(size=(n, 7)).astype(np.float32)}
                action = _pick(rng, [np.full((n, 7), np.nan, np.float32), np.zeros((n, 5), np.float32),
                                     np.zeros((n + 1, 7), np.float32)])
                needles = ("action", "nan", "batch")
            yield Case(f"model.predict({ {k: np.shape(v) for k, v in obs.items()} }, action {np.shape(action)})",
                       lambda o=obs, a=action: model.predict(o.get("image"), o.get("state"), a), needles)
        elif which == 1:
            obs, needles = _bad_observation(rng, 1, size)
            single = {k: (v[0] if isinstance(v, list) else np.asarray(v)[0]) for k, v in obs.items()}
            yield Case(f"WorldModelEnv.reset_from_observation({ {k: np.shape(v) for k, v in single.items()} })",
                       lambda o=single: env.reset_from_observation(o, n), needles)
        else:
            good = {"image": rng.integers(0, 255, (size, size, 3), dtype=np.uint8),
                    "state": rng.normal(size=7).astype(np.float32), "instruction": "x"}
            td = env.reset_from_observation(good, n)
            action = _pick(rng, [torch.full((n, 7), float("nan")), torch.zeros(n, 6), torch.full((n, 7), float("inf"))])
            td.set("action", action)
            yield Case(f"WorldModelEnv.step(action {tuple(action.shape)} {action.flatten()[0].item()})",
                       lambda t=td: env.step(t), ("action", "nan", "inf", "finite", "batch"))


# ---------------------------------------------------------------------- the SITCOM wrapper
def wrapper_cases(rng, count: int):
    import gymnasium as gym

    import sitcom_gym
    from sitcom_gym.wrapper import SITCOM

    inner = gym.make("WidowX-PutCarrotOnPlate-v0", image_size=32)

    def greedy(obs):
        return np.zeros(7, np.float32)

    args = [
        ("num_candidates", [0, -1, 2.5, "3", None, True]),
        ("horizon", [0, -2, 0.5, "4", None]),
        ("temperature", [-0.1, float("nan"), float("-inf"), "warm", [1.0]]),
        ("execute", ["everything", 0, -1, 2.0, None, False]),
        ("planner", ["beam", 0, None]),
        ("algorithm", ["beam", 0, None]),
        ("reward", ["nonsense", 7]),
        ("workers", [-1, 0.5, "1"]),
        ("policy", [42, None, "no_such_policy"]),
    ]
    wrapped = sitcom_gym.SITCOM(inner, greedy, num_candidates=2, horizon=2)
    wrapped.reset(seed=0)
    for _ in range(count):
        if rng.random() < 0.6:
            key, values = _pick(rng, args)
            value = _pick(rng, values)
            kwargs = {"policy": greedy, key: value}
            yield Case(f"SITCOM(env, {kwargs!r:.120})", lambda k=kwargs: SITCOM(inner, **k), (key, str(value)))
        else:
            action = _pick(rng, [np.full(7, np.nan), np.zeros(6), np.zeros((2, 7)), np.array(["a"] * 7),
                                 np.array([0, 0, 0, 0, 0, np.inf, 0])])
            before = inner.unwrapped.get_sim_state()

            def unchanged(before=before):
                return None if inner.unwrapped.get_sim_state().equals(before) else "a rejected action moved the env"

            yield Case(f"SITCOM.step({action!r:.80})", lambda a=action: wrapped.step(a),
                       ("action", "shape", "nan", "finite"), after=unchanged)
    wrapped.close()


FAMILIES = {
    "env_action": env_action_cases,
    "gym_make": gym_make_cases,
    "yaml_config": yaml_config_cases,
    "checkpoint": checkpoint_cases,
    "episode": episode_cases,
    "policy_obs": policy_obs_cases,
    "world_model": world_model_cases,
    "wrapper": wrapper_cases,
}
_NEEDS_DIR = {"yaml_config", "checkpoint", "episode"}


def run_family(name: str, count: int, seed: int) -> dict:
    """Runs ``count`` cases of one family in this process: tried, handled, and the unhandled ones."""
    rng = np.random.default_rng(seed)
    tried, failures = 0, []
    with tempfile.TemporaryDirectory(prefix=f"fuzz_{name}_") as tmp:
        factory = FAMILIES[name]
        cases = factory(rng, count, Path(tmp)) if name in _NEEDS_DIR else factory(rng, count)
        for case in cases:
            tried += 1
            reason = judge(case)
            if reason is not None:
                failures.append({"case": case.desc, "reason": reason})
        leftovers = [p.name for p in Path(tmp).rglob("*.tmp*")]
        if leftovers:
            failures.append({"case": "temporary files", "reason": f"half-written files left: {leftovers}"})
    return {"family": name, "tried": tried, "handled": tried - len(failures), "failures": failures}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=200, help="cases per family")
    parser.add_argument("--families", nargs="*", default=list(FAMILIES), choices=list(FAMILIES))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=900, help="seconds per family (a hang counts as unhandled)")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(run_family(args.child, args.cases, args.seed)))
        return 0
    print(f"fuzzed inputs, {args.cases} cases per family, seed {args.seed}")
    print(f"{'family':14s} {'tried':>6s} {'handled':>8s} {'time':>7s}")
    total_tried = total_handled = 0
    for k, name in enumerate(args.families):
        t0 = time.perf_counter()
        cmd = [sys.executable, __file__, "--child", name, "--cases", str(args.cases), "--seed", str(args.seed + k)]
        env = dict(os.environ, SITCOM_NO_PROGRESS="1")
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout, env=env)
            lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
            if proc.returncode != 0 or not lines:
                res = {"family": name, "tried": 1, "handled": 0,
                       "failures": [{"case": "whole family", "reason": f"child exited {proc.returncode} "
                                     f"(negative: killed by signal): {proc.stderr[-500:]}"}]}
            else:
                res = json.loads(lines[-1])
        except subprocess.TimeoutExpired:
            res = {"family": name, "tried": 1, "handled": 0,
                   "failures": [{"case": "whole family", "reason": f"hang: no result after {args.timeout} s"}]}
        total_tried += res["tried"]
        total_handled += res["handled"]
        print(f"{name:14s} {res['tried']:6d} {res['handled']:8d} {time.perf_counter() - t0:6.1f}s", flush=True)
        for f in res["failures"][:10]:
            print(f"    UNHANDLED {f['case']}\n        -> {f['reason']}")
    print(f"{'total':14s} {total_tried:6d} {total_handled:8d}")
    return 0 if total_tried == total_handled else 1


if __name__ == "__main__":
    sys.exit(main())
