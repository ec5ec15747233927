"""Fault injection: a data collection killed with SIGKILL resumes to exactly the uninterrupted dataset;
trainings crashed right after a checkpoint resume to bit-identical weights and metrics.

The full randomized version (several kills per run, also for training and the eval sweep)
is benchmarks/fault_injection.py.
"""

import json
import signal
import subprocess
import sys
import time

import pytest

from benchmarks import fault_injection as bench
from reliability_helpers import single_torch_thread


def _collect_cmd(out):
    return [sys.executable, "-m", "sitcom_gym.trainers.collect", "--out", str(out), "--tasks", "put_carrot_on_plate",
            "--episodes-per-task", "3", "--max-attempts-per-task", "3", "--noise", "0.3", "--keep-failures", "true",
            "--image-size", "32", "--seed", "5"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("collect") / "reference"
    subprocess.run(_collect_cmd(out), check=True, capture_output=True, env=bench._env())
    return out


def test_collect_killed_mid_run_resumes_to_the_same_dataset(reference, tmp_path):
    out = tmp_path / "killed"
    proc = subprocess.Popen(_collect_cmd(out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=bench._env())
    log = out / "attempts.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:  # kill once the first episode is on disk
        if log.exists() and log.read_text().count("\n") >= 1:
            break
        time.sleep(0.01)
    assert proc.poll() is None, "collection finished before it could be killed"
    proc.send_signal(signal.SIGKILL)  # inside the second episode: no fixed wait, a fast machine ends it in ~0.1 s
    proc.wait()

    problems, seen = bench.check_files(out)
    assert problems == []
    kept_before = len(list(out.glob("episode_*.hdf5")))
    assert 1 <= kept_before < 3

    subprocess.run(_collect_cmd(out), check=True, capture_output=True, env=bench._env())
    items, lost, diffs = bench.compare_collect(reference, out)
    assert items == 3 and lost == 0 and diffs == []
    assert bench.check_files(out)[0] == []


def test_collect_rerun_after_completion_redoes_nothing(reference, tmp_path):
    before = {p.name: p.stat().st_mtime_ns for p in reference.glob("episode_*.hdf5")}
    subprocess.run(_collect_cmd(reference), check=True, capture_output=True, env=bench._env())
    assert {p.name: p.stat().st_mtime_ns for p in reference.glob("episode_*.hdf5")} == before


class _Crash(Exception):
    pass


def _crash_after_checkpoint(module, monkeypatch, at_step, kind_key="kind"):
    """Makes ``module.save_checkpoint`` raise right after writing the run checkpoint of ``at_step``."""
    real = module.save_checkpoint

    def save_then_crash(path, state):
        result = real(path, state)
        if state.get("step") == at_step and str(path).endswith("checkpoint.pt"):
            raise _Crash(f"simulated crash after step {at_step}")
        return result

    monkeypatch.setattr(module, "save_checkpoint", save_then_crash)


def test_dynamics_training_resumes_bit_identically(reference, tmp_path, monkeypatch):
    from sitcom_gym.trainers import dynamics
    from sitcom_gym.trainers.common import make_config

    def cfg(out):
        return make_config(dynamics.DynamicsTrainConfig, dict(
            data_dirs=[str(reference)], out_dir=str(out), steps=12, batch_size=4,
            arch="patch_transformer",
            patch_transformer=dict(image_size=32, dim=32, heads=2, encoder_layers=1, decoder_layers=1),
            perceptual_weight=0.0, checkpoint_every=4, log_every=2,
            holdout_every=1000, warmup_steps=2, num_threads=1, seed=1))

    with single_torch_thread():
        dynamics.train(cfg(tmp_path / "straight"))
        with monkeypatch.context() as patch:
            _crash_after_checkpoint(dynamics, patch, at_step=8)
            with pytest.raises(_Crash):
                dynamics.train(cfg(tmp_path / "crashed"))
        dynamics.train(cfg(tmp_path / "crashed"))
    items, lost, diffs = bench.compare_dynamics(tmp_path / "straight", tmp_path / "crashed")
    assert lost == 0 and diffs == [], diffs
    records = [json.loads(line) for line in (tmp_path / "crashed" / "metrics.jsonl").read_text().splitlines()]
    keys = [(r["step"], r.get("event")) for r in records]
    assert len(keys) == len(set(keys)), "the resumed run logged some steps twice"


@pytest.mark.parametrize("object_loss", [False, True], ids=["plain", "object_head"])
def test_vla_sft_training_resumes_bit_identically(reference, tmp_path, monkeypatch, object_loss):
    from sitcom_gym.trainers import vla_sft
    from sitcom_gym.trainers.common import make_config

    extra = dict(object_loss_weight=1.0, object_data_dirs=[str(reference)], object_batch_size=3) \
        if object_loss else {}
    model = dict(d_model=32, depth=1, heads=2, patch_size=8, **({"keypoints": 4} if object_loss else {}))

    def cfg(out):
        return make_config(vla_sft.VLASFTConfig, dict(
            data_dirs=[str(reference)], out_dir=str(out), steps=12, batch_size=4, model=model, eval_every=0,
            checkpoint_every=4, log_every=3, warmup_steps=2, num_threads=1, seed=1, **extra))

    with single_torch_thread():
        vla_sft.train(cfg(tmp_path / "straight"))
        with monkeypatch.context() as patch:
            _crash_after_checkpoint(vla_sft, patch, at_step=8)
            with pytest.raises(_Crash):
                vla_sft.train(cfg(tmp_path / "crashed"))
        vla_sft.train(cfg(tmp_path / "crashed"))
    items, lost, diffs = bench.compare_vla(tmp_path / "straight", tmp_path / "crashed")
    assert lost == 0 and diffs == [], diffs
