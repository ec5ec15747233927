"""sitcom-eval --device and --num-gpus: the CPU default changes no stored spec, a missing device exits
with code 2 naming it, and Ray tasks ask for the GPUs given."""

import sys
import types

import pytest
import torch

from sitcom_gym.devices import available_devices
from sitcom_gym.eval import cli, runner
from sitcom_gym.eval.methods import EpisodeSpec

TINY = ["--tasks", "PutCarrotOnPlate", "--methods", "sitcom-envsim", "--episodes", "1", "--policy", "random"]
needs_no_cuda = pytest.mark.skipif(torch.cuda.is_available(), reason="checks a machine without CUDA")


def test_the_cpu_default_leaves_the_spec_cell_and_file_name_as_they_were():
    spec = cli.episode_specs(cli.parse_args(TINY))[0]
    assert spec.device == "cpu"
    assert "device" not in spec.to_dict() and "device" not in spec.cell()
    assert EpisodeSpec.from_dict(spec.to_dict()) == spec
    assert "dev-" not in spec.cell_slug()


def test_another_device_is_part_of_the_spec_cell_and_file_name():
    spec = EpisodeSpec(task="PutCarrotOnPlate", method="sft", seed=1000, device="cuda:1")
    assert spec.to_dict()["device"] == "cuda:1" and spec.cell()["device"] == "cuda:1"
    assert EpisodeSpec.from_dict(spec.to_dict()) == spec
    assert spec.cell_slug().endswith("__dev-cuda1")


@needs_no_cuda
def test_a_missing_device_exits_with_code_2_naming_it_and_the_available_ones(capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.parse_args(TINY + ["--device", "cuda"])
    assert exit_.value.code == 2
    assert (f"sitcom-eval: error: Device 'cuda' is not available on this machine; available: "
            f"{', '.join(available_devices())}.") in capsys.readouterr().err


@pytest.mark.parametrize("extra, message", [
    (["--device", "gpu"], "Unknown device 'gpu'"),
    (["--num-gpus", "1"], "num_gpus 1 sets the GPUs of Ray tasks; backend 'serial' runs none"),
    (["--backend", "ray", "--address", "auto", "--device", "cuda"], "needs --num-gpus > 0"),
    (["--backend", "ray", "--address", "auto", "--device", "auto", "--num-gpus", "1"], "device 'auto' would resolve"),
])
def test_bad_device_options_exit_with_code_2(capsys, extra, message):
    with pytest.raises(SystemExit) as exit_:
        cli.parse_args(TINY + extra)
    assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_a_ray_cluster_run_keeps_the_named_gpu_device_and_gpu_share():
    cfg = cli.parse_args(TINY + ["--backend", "ray", "--address", "auto", "--device", "cuda", "--num-gpus", "0.5"])
    assert cfg.num_gpus == 0.5 and {s.device for s in cli.episode_specs(cfg)} == {"cuda"}


def test_ray_task_options_ask_for_the_gpus_given():
    assert runner.ray_task_options() == {"num_cpus": 1, "max_retries": 1}
    assert runner.ray_task_options(0.25) == {"num_cpus": 1, "max_retries": 1, "num_gpus": 0.25}
    with pytest.raises(ValueError, match="num_gpus must be a number >= 0, got -1"):
        runner.ray_task_options(-1)


def test_run_specs_hands_the_gpu_share_to_every_ray_task(tmp_path, monkeypatch):
    requested, submitted = [], []
    fake = types.SimpleNamespace(
        is_initialized=lambda: True,
        remote=lambda **options: requested.append(options) or (lambda task: types.SimpleNamespace(
            remote=lambda spec_dict: submitted.append(spec_dict) or len(submitted))),
        wait=lambda refs, num_returns: (refs[:1], refs[1:]),
        get=lambda ref: ({"success": False, "steps": 0, "timing": {"per_action_s": 0.0}}, {}),
        cancel=lambda ref, force: None)
    monkeypatch.setitem(sys.modules, "ray", fake)
    monkeypatch.setattr(runner, "store_result", lambda out, spec, result, files: None)
    specs = [EpisodeSpec(task="PutCarrotOnPlate", method="random", seed=1000 + i) for i in range(2)]
    runner.run_specs(specs, tmp_path, backend="ray", num_gpus=0.5)
    assert requested == [{"num_cpus": 1, "max_retries": 1, "num_gpus": 0.5}]
    assert len(submitted) == 2


def test_run_specs_refuses_gpus_for_the_serial_backend(tmp_path):
    with pytest.raises(ValueError, match="num_gpus=1 sets the GPUs of Ray tasks; backend 'serial' runs none"):
        runner.run_specs([], tmp_path, num_gpus=1)
