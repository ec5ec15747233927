"""Data-parallel training under torchrun (gloo, 2 CPU processes), for the VLA SFT and dynamics
trainers: it follows the 1-process run, and a run killed with SIGKILL resumes to the weights of an
uninterrupted one.

Slow: each torchrun launch starts three Python processes that import torch (10-40 s on 2 cores).
"""

import dataclasses
import json
from typing import Callable

import numpy as np
import pytest
import torch
from test_dynamics import TINY_CONV, _square_episode
from test_vla_sft import _config as _vla_config
from test_vla_sft import _write_dataset

from sitcom_gym.data.episodes import write_episode
from sitcom_gym.trainers.common import make_config
from sitcom_gym.trainers.distributed import launch

pytestmark = pytest.mark.slow
STEPS, BATCH = 24, 16
KILLED_AFTER = 17  # steps done when process 0 kills itself: after the step-10 checkpoint and step-15 log line

# argv: module, the "package.module.function" called once per step, steps done before process 0 dies, the
# module's arguments. Process 0 dies with SIGKILL when that function is called once more (torchrun then
# stops the other process).
KILLING_LAUNCHER = """
import importlib, os, signal, sys

module, called, steps_done = sys.argv[1], sys.argv[2], int(sys.argv[3])
owner_name, _, name = called.rpartition(".")
owner, calls = importlib.import_module(owner_name), []
real = getattr(owner, name)

def call_or_die(*args, **kwargs):
    calls.append(1)
    if len(calls) > steps_done and os.environ["RANK"] == "0":
        os.kill(os.getpid(), signal.SIGKILL)
    return real(*args, **kwargs)

setattr(owner, name, call_or_die)
importlib.import_module(module).main(sys.argv[4:])
"""


@dataclasses.dataclass
class Trainer:
    """How to run one trainer tiny: its data, its config, its command line and its exported weights."""

    module: str
    called_once_per_step: str
    write_data: Callable
    config: Callable  # (root, data, run) -> config
    arguments: Callable  # config -> command-line arguments giving it back
    weights: str  # the exported file, relative to the run folder


def _vla_arguments(cfg):
    args = ["--data-dirs", ",".join(cfg.data_dirs), "--out-dir", cfg.out_dir, "--steps", str(cfg.steps),
            "--batch-size", str(cfg.batch_size), "--lr", str(cfg.lr), "--warmup-steps", str(cfg.warmup_steps),
            "--eval-every", "0", "--checkpoint-every", str(cfg.checkpoint_every), "--log-every", str(cfg.log_every),
            "--num-threads", "1", "--seed", str(cfg.seed), "--device", "cpu"]
    for name in ("patch_size", "d_model", "depth", "heads"):
        args += [f"--model.{name.replace('_', '-')}", str(getattr(cfg.model, name))]
    return args


def _square_data(folder):
    for i in range(6):
        write_episode(folder / f"episode_{i:06d}.hdf5", _square_episode(i))
    return folder


def _dynamics_config(root, data, run):
    from sitcom_gym.trainers.dynamics import DynamicsTrainConfig

    return make_config(DynamicsTrainConfig, dict(
        data_dirs=[str(data)], out_dir=str(root / run), steps=STEPS, batch_size=BATCH, lr=3e-3, warmup_steps=1,
        perceptual_weight=0.0, holdout_every=3, log_every=5, checkpoint_every=10, l_train=2, device="cpu",
        arch="conv_film", conv_film=TINY_CONV))


def _dynamics_arguments(cfg):
    args = ["--data-dirs", ",".join(cfg.data_dirs), "--out-dir", cfg.out_dir, "--steps", str(cfg.steps),
            "--batch-size", str(cfg.batch_size), "--lr", str(cfg.lr), "--warmup-steps", str(cfg.warmup_steps),
            "--perceptual-weight", "0", "--holdout-every", "3", "--log-every", str(cfg.log_every),
            "--checkpoint-every", str(cfg.checkpoint_every), "--l-train", str(cfg.l_train), "--num-threads", "1",
            "--device", "cpu", "--arch", "conv_film"]
    for name, value in TINY_CONV.items():
        args += [f"--conv_film.{name.replace('_', '-')}", str(value)]
    return args


TRAINERS = {
    "vla_sft": Trainer("sitcom_gym.trainers.vla_sft", "sitcom_gym.trainers.vla_sft.sft_step", _write_dataset,
                       lambda root, data, run: _vla_config(root, data, run=run, steps=STEPS, batch_size=BATCH,
                                                           device="cpu"),
                       _vla_arguments, "policy.pt"),
    "dynamics": Trainer("sitcom_gym.trainers.dynamics", "sitcom_gym.world_model.dynamics.unroll", _square_data,
                        _dynamics_config, _dynamics_arguments, "model.pt"),
}


def _torchrun(target, args, nproc=2):
    """``target args`` as ``nproc`` torchrun processes of one thread each."""
    return launch(target, args, processes=nproc, threads_per_process=1, timeout=300)


def _losses(run_dir):
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return [(r["step"], r["loss"]) for r in rows if "loss" in r]


@pytest.fixture(scope="module", params=sorted(TRAINERS))
def runs(request, tmp_path_factory):
    """A trainer, its tiny dataset, its 1-process run (batch 16) and its 2-process run (8 per process)."""
    import importlib

    trainer = TRAINERS[request.param]
    root = tmp_path_factory.mktemp(request.param)
    data = trainer.write_data(root / "data")
    importlib.import_module(trainer.module).train(trainer.config(root, data, "one"))
    two = _torchrun(["-m", trainer.module], trainer.arguments(trainer.config(root, data, "two")))
    assert two.returncode == 0, two.stderr[-3000:]
    return trainer, root, data


def test_two_processes_follow_the_one_process_run(runs):
    trainer, root, _ = runs
    a, b = _losses(root / "one"), _losses(root / "two")
    assert [s for s, _ in a] == [s for s, _ in b] == list(range(5, STEPS + 1, 5)) + [STEPS]
    np.testing.assert_allclose([v for _, v in b], [v for _, v in a], rtol=0.01)
    assert max(v for _, v in a) > 1.05 * min(v for _, v in a)  # the curve moves far more than the tolerance
    wa = torch.load(root / "one" / trainer.weights, weights_only=False)["model"]
    wb = torch.load(root / "two" / trainer.weights, weights_only=False)["model"]
    assert wa.keys() == wb.keys()
    for key in wa:
        if key.endswith("self_attn.in_proj_bias"):  # the key bias: softmax ignores it, so its gradient is rounding
            d = wa[key].shape[0] // 3               # noise, which Adam scales up to steps of size lr
            wa[key], wb[key] = torch.cat([wa[key][:d], wa[key][2 * d:]]), torch.cat([wb[key][:d], wb[key][2 * d:]])
        # rounding differs (sums over shards), and Adam turns it into ~1e-5 weight differences: tolerate 1e-4, a
        # thousandth of what 24 steps of lr 3e-3 can move a weight
        torch.testing.assert_close(wb[key], wa[key], rtol=1e-3, atol=1e-4, msg=key)
    # process 0 alone wrote: each log line once, and the run's record says two processes
    assert len([r for r in (root / "two" / "metrics.jsonl").read_text().splitlines() if '"loss"' in r]) == len(b)
    record = torch.load(root / "two" / "checkpoint.pt", weights_only=False)
    assert (record["world_size"], record["device"]) == (2, "cpu")


def test_a_killed_two_process_run_resumes_to_the_uninterrupted_weights(runs):
    trainer, root, data = runs
    launcher = root / "killing_launcher.py"
    launcher.write_text(KILLING_LAUNCHER)
    args = trainer.arguments(trainer.config(root, data, "killed"))
    killed = _torchrun([str(launcher), trainer.module, trainer.called_once_per_step, str(KILLED_AFTER)], args)
    assert killed.returncode != 0
    assert torch.load(root / "killed" / "checkpoint.pt", weights_only=False)["step"] == 10
    assert _losses(root / "killed")[-1][0] == 15  # logged past the checkpoint
    resumed = _torchrun(["-m", trainer.module], args)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert _losses(root / "killed") == _losses(root / "two")  # the lines past the checkpoint were redone once
    straight = torch.load(root / "two" / trainer.weights, weights_only=False)["model"]
    again = torch.load(root / "killed" / trainer.weights, weights_only=False)["model"]
    for key in straight:
        assert torch.equal(again[key], straight[key]), key
