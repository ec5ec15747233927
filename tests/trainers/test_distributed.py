"""Data-parallel training under torchrun (gloo, 2 CPU processes): it follows the 1-process run and
a run killed with SIGKILL resumes to the weights of an uninterrupted one.

Slow: each torchrun launch starts three Python processes that import torch (10-40 s on 2 cores).
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch
from test_vla_sft import _config, _write_dataset

from sitcom_gym.trainers import vla_sft

STEPS, BATCH = 24, 16
KILLED_AFTER = 17  # steps done when process 0 kills itself: after the step-10 checkpoint and step-15 log line
pytestmark = pytest.mark.slow

# Process 0 dies with SIGKILL once it has done KILLED_AFTER steps (torchrun then stops the other process).
KILLING_LAUNCHER = f"""
import os, signal, sys
from sitcom_gym.trainers import vla_sft

real_step = vla_sft.sft_step

def step_then_die(cfg, model, inputs, optimizer, step, *args, **kwargs):
    out = real_step(cfg, model, inputs, optimizer, step, *args, **kwargs)
    if step + 1 == {KILLED_AFTER} and os.environ["RANK"] == "0":
        os.kill(os.getpid(), signal.SIGKILL)
    return out

vla_sft.sft_step = step_then_die
vla_sft.main(sys.argv[1:])
"""


def _arguments(cfg):
    """Command-line arguments that give ``cfg`` (a tiny run's config) back."""
    args = ["--data-dirs", ",".join(cfg.data_dirs), "--out-dir", cfg.out_dir, "--steps", str(cfg.steps),
            "--batch-size", str(cfg.batch_size), "--lr", str(cfg.lr), "--warmup-steps", str(cfg.warmup_steps),
            "--eval-every", "0", "--checkpoint-every", str(cfg.checkpoint_every), "--log-every", str(cfg.log_every),
            "--num-threads", "1", "--seed", str(cfg.seed), "--device", "cpu"]
    for name in ("patch_size", "d_model", "depth", "heads"):
        args += [f"--model.{name.replace('_', '-')}", str(getattr(cfg.model, name))]
    return args


def _torchrun(target, args, nproc=2):
    """Runs ``python -m torch.distributed.run --nproc_per_node nproc --standalone target args``."""
    env = {**os.environ, "SITCOM_NO_PROGRESS": "1", "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", str(nproc),
                           "--standalone", *target, *args], capture_output=True, text=True, env=env, timeout=300)


def _losses(run_dir):
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return [(r["step"], r["loss"]) for r in rows if "loss" in r]


def _weights(run_dir):
    return torch.load(run_dir / "policy.pt", weights_only=False)["model"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A dataset, its 1-process run (batch 16) and its 2-process run (8 frames per process)."""
    root = tmp_path_factory.mktemp("distributed")
    data = _write_dataset(root / "data")
    one = vla_sft.train(_config(root, data, run="one", steps=STEPS, batch_size=BATCH, device="cpu"))
    two = _torchrun(["-m", "sitcom_gym.trainers.vla_sft"],
                    _arguments(_config(root, data, run="two", steps=STEPS, batch_size=BATCH)))
    assert two.returncode == 0, two.stderr[-3000:]
    return root, data, one, json.loads(two.stdout)


def test_two_processes_follow_the_one_process_run(runs):
    root, _, one, two = runs
    assert (one["world_size"], two["world_size"]) == (1, 2)
    assert two["device"] == "cpu" and two["frames"] == one["frames"]
    a, b = _losses(root / "one"), _losses(root / "two")
    assert [s for s, _ in a] == [s for s, _ in b] == list(range(5, STEPS + 1, 5)) + [STEPS]
    np.testing.assert_allclose([v for _, v in b], [v for _, v in a], rtol=0.01)
    assert a[-1][1] < 0.8 * a[0][1]  # the runs learn, so following the curve says something
    wa, wb = _weights(root / "one"), _weights(root / "two")
    assert wa.keys() == wb.keys()
    for key in wa:
        if key.endswith("self_attn.in_proj_bias"):  # the key bias: softmax ignores it, so its gradient is rounding
            d = wa[key].shape[0] // 3               # noise, which Adam scales up to steps of size lr
            wa[key], wb[key] = torch.cat([wa[key][:d], wa[key][2 * d:]]), torch.cat([wb[key][:d], wb[key][2 * d:]])
        torch.testing.assert_close(wb[key], wa[key], rtol=1e-4, atol=1e-5, msg=key)
    # only process 0 wrote: one log line per logging step, one record of the run
    assert len((root / "two" / "metrics.jsonl").read_text().splitlines()) == len(b)
    assert torch.load(root / "two" / "checkpoint.pt", weights_only=False)["world_size"] == 2


def test_a_killed_two_process_run_resumes_to_the_uninterrupted_weights(runs):
    root, data, _, _ = runs
    launcher = root / "killing_launcher.py"
    launcher.write_text(KILLING_LAUNCHER)
    args = _arguments(_config(root, data, run="killed", steps=STEPS, batch_size=BATCH))
    killed = _torchrun([str(launcher)], args)
    assert killed.returncode != 0
    assert torch.load(root / "killed" / "checkpoint.pt", weights_only=False)["step"] == 10
    assert _losses(root / "killed")[-1][0] == KILLED_AFTER - KILLED_AFTER % 5  # logged past the checkpoint
    resumed = _torchrun(["-m", "sitcom_gym.trainers.vla_sft"], args)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert _losses(root / "killed") == _losses(root / "two")  # the lines past the checkpoint were redone once
    straight, again = _weights(root / "two"), _weights(root / "killed")
    for key in straight:
        assert torch.equal(again[key], straight[key]), key
