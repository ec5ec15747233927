"""Devices and precision in the trainers: names resolve or fail naming what is available, runs record
where they trained, and a run checkpoint written on a GPU resumes on this machine's CPU."""

import io
import json
import zipfile

import pytest
import torch
from test_vla_sft import _config, _write_dataset

from sitcom_gym.devices import autocast, available_devices, check_precision, resolve_device
from sitcom_gym.trainers import vla_sft
from sitcom_gym.trainers.common import RunConfig, start_run

HAS_CUDA, HAS_MPS = torch.cuda.is_available(), torch.backends.mps.is_available()
needs_cpu_only = pytest.mark.skipif(HAS_CUDA or HAS_MPS, reason="checks a machine without CUDA or MPS")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return _write_dataset(tmp_path_factory.mktemp("device_data"), episodes_per_task=1, steps=8)


def test_cpu_resolves_and_auto_picks_the_best_device_here():
    assert resolve_device("cpu") == torch.device("cpu")
    expected = "cuda" if HAS_CUDA else "mps" if HAS_MPS else "cpu"
    assert resolve_device("auto").type == expected
    assert available_devices()[0] == "cpu"


@needs_cpu_only
@pytest.mark.parametrize("name", ["cuda", "cuda:1", "mps"])
def test_an_unavailable_device_is_an_error_naming_it_and_the_available_ones(name):
    with pytest.raises(ValueError) as err:
        resolve_device(name)
    assert str(err.value) == f"Device {name!r} is not available on this machine; available: cpu."


def test_fp32_adds_no_autocast_and_bf16_autocasts_on_the_cpu():
    cpu = torch.device("cpu")
    x = torch.ones(2, 2)
    with autocast(cpu, "fp32"):
        assert not torch.is_autocast_enabled("cpu") and (x @ x).dtype == torch.float32
    with autocast(cpu, "bf16"):
        assert (x @ x).dtype == torch.bfloat16
    with pytest.raises(ValueError, match="Unknown precision 'fp16'; choose one of fp32, bf16"):
        check_precision("fp16", cpu)


def test_a_cpu_run_records_its_device_and_precision(dataset, tmp_path):
    summary = vla_sft.train(_config(tmp_path, dataset, steps=4, batch_size=4, device="cpu", checkpoint_every=2))
    assert (summary["device"], summary["precision"], summary["world_size"]) == ("cpu", "fp32", 1)
    run = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=False)
    assert (run["device"], run["precision"], run["world_size"]) == ("cpu", "fp32", 1)
    policy = torch.load(tmp_path / "run" / "policy.pt", weights_only=False)
    assert policy["meta"]["device"] == "cpu" and policy["meta"]["config"]["device"] == "cpu"
    assert json.loads((tmp_path / "run" / "config.json").read_text())["precision"] == "fp32"


def test_device_auto_trains_on_the_device_it_resolves_to(dataset, tmp_path):
    summary = vla_sft.train(_config(tmp_path, dataset, steps=2, batch_size=4, device="auto"))
    assert summary["device"] == str(resolve_device("auto"))


def test_a_bf16_run_on_the_cpu_learns_and_exports_float32_weights(dataset, tmp_path):
    vla_sft.train(_config(tmp_path, dataset, steps=30, batch_size=8, device="cpu", precision="bf16"))
    losses = [r["loss"] for r in map(json.loads, (tmp_path / "run" / "metrics.jsonl").read_text().splitlines())]
    assert losses[-1] < 0.8 * losses[0], losses
    policy = torch.load(tmp_path / "run" / "policy.pt", weights_only=False)
    assert policy["meta"]["precision"] == "bf16"
    assert {t.dtype for t in policy["model"].values() if t.is_floating_point()} == {torch.float32}


@needs_cpu_only
def test_device_cuda_here_fails_on_the_command_line_before_writing_anything(dataset, tmp_path):
    out = tmp_path / "never"
    with pytest.raises(ValueError, match="Device 'cuda' is not available on this machine; available: cpu"):
        vla_sft.main(["--data-dirs", str(dataset), "--out-dir", str(out), "--steps", "2", "--device", "cuda"])
    assert not out.exists()


@needs_cpu_only
@pytest.mark.parametrize("module, data_flag", [("vla_sft", "--data-dirs"), ("vla_imagination", "--data-dirs"),
                                               ("dynamics", "--data-dirs"), ("reward_model", "--data-dirs"),
                                               ("reward_ranker", "--data-files")])
def test_every_trainer_resolves_its_device_before_it_reads_anything(module, data_flag, tmp_path):
    import importlib

    trainer = importlib.import_module(f"sitcom_gym.trainers.{module}")
    with pytest.raises(ValueError, match="Device 'cuda' is not available on this machine"):
        trainer.main([data_flag, str(tmp_path / "missing"), "--out-dir", str(tmp_path / "run"), "--device", "cuda"])
    assert not (tmp_path / "run").exists()


def test_under_torchrun_a_numbered_cuda_device_is_an_error(monkeypatch):
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("RANK", "1")
    monkeypatch.setenv("LOCAL_RANK", "1")
    with pytest.raises(ValueError, match="each process takes cuda:LOCAL_RANK; give device 'cuda' or 'auto', "
                                         "not 'cuda:0'"):
        start_run(RunConfig(device="cuda:0"))


def _as_if_written_on_a_gpu(path):
    """Rewrites a torch checkpoint so that every tensor's storage says it lives on cuda:0."""
    source = zipfile.ZipFile(io.BytesIO(path.read_bytes()))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as target:
        for info in source.infolist():
            data = source.read(info.filename)
            if info.filename.endswith("/data.pkl"):
                assert b"X\x03\x00\x00\x00cpu" in data  # the location tag of the storages (pickle protocol 2)
                data = data.replace(b"X\x03\x00\x00\x00cpu", b"X\x06\x00\x00\x00cuda:0")
            target.writestr(info.filename, data)
    path.write_bytes(out.getvalue())


class _Killed(Exception):
    pass


def test_a_run_checkpoint_written_on_a_gpu_resumes_on_this_cpu(dataset, tmp_path, monkeypatch):
    def cfg(run):
        return _config(tmp_path, dataset, run=run, steps=8, batch_size=4, checkpoint_every=4, device="cpu")

    vla_sft.train(cfg("straight"))
    real_save = vla_sft.save_checkpoint

    def save_then_die(path, state):
        real_save(path, state)
        if state["step"] == 4:
            raise _Killed

    with monkeypatch.context() as patch:
        patch.setattr(vla_sft, "save_checkpoint", save_then_die)
        with pytest.raises(_Killed):
            vla_sft.train(cfg("moved"))
    checkpoint = tmp_path / "moved" / "checkpoint.pt"
    _as_if_written_on_a_gpu(checkpoint)
    if not HAS_CUDA:  # loading without a map_location would fail here
        with pytest.raises(RuntimeError, match="CUDA"):
            torch.load(checkpoint, weights_only=False)
    vla_sft.train(cfg("moved"))
    a = torch.load(tmp_path / "straight" / "policy.pt", weights_only=False)["model"]
    b = torch.load(tmp_path / "moved" / "policy.pt", weights_only=False)["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)
