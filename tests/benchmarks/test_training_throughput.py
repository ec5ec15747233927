"""benchmarks/training_throughput.py: a tiny run of both trainers with 1 and 2 processes, its table, bad arguments."""

import json
import math
import re

import pytest
import yaml

from benchmarks import training_throughput as bench

TINY_DYNAMICS = {"arch": "conv_film", "perceptual_weight": 0.0,
                 "conv_film": {"image_size": 16, "patch_size": 4, "channels": 8, "encoder_blocks": 1,
                               "middle_blocks": 1, "decoder_blocks": 1, "cond_dim": 16}}
TINY_VLA = {"model": {"patch_size": 8, "d_model": 32, "depth": 1, "heads": 2}}
ROW = re.compile(r"\| (\w+) \| (\d+) \| (\d+) \| (\d+) \| (\d+) \| ([\d.]+) \| (\d+) \((\d+)\) \| ([\d.]+) \| ([\d.]+) \|")


@pytest.fixture
def tiny_recipes(tmp_path):
    (tmp_path / "dynamics.yaml").write_text(yaml.safe_dump(TINY_DYNAMICS))
    (tmp_path / "vla.yaml").write_text(yaml.safe_dump(TINY_VLA))
    return ["--dynamics-config", str(tmp_path / "dynamics.yaml"), "--vla-config", str(tmp_path / "vla.yaml")]


@pytest.mark.slow  # four torchrun launches (six trainer processes), ~50 s on 2 busy cores
def test_a_tiny_run_times_both_trainers_with_one_and_two_processes(tiny_recipes, tmp_path, capsys):
    rows = bench.main([*tiny_recipes, "--threads", "2", "--batch-size", "4", "--warmup", "2", "--steps", "5",
                       "--episodes", "6", "--work-dir", str(tmp_path / "work")])
    out = capsys.readouterr().out
    assert "threads: 1 process x 2 threads, 2 processes x 1 thread (2 per run;" in out
    assert "device: cpu (gloo between processes), precision fp32" in out
    assert "a sample is one 3-step window" in out and "vla_sft: compact VLA, d_model 32, depth 1" in out
    printed = [ROW.fullmatch(line).groups() for line in out.splitlines() if ROW.fullmatch(line)]
    assert [(t, int(p), int(th), int(b), int(s)) for t, p, th, b, s, *_ in printed] == [
        ("dynamics", 1, 2, 4, 5), ("dynamics", 2, 1, 4, 5), ("vla_sft", 1, 2, 4, 5), ("vla_sft", 2, 1, 4, 5)]
    for (*_, seconds, median_ms, min_ms, samples, ratio), row in zip(printed, rows):
        assert all(math.isfinite(float(v)) and float(v) > 0 for v in (seconds, samples, ratio))
        assert float(samples) == pytest.approx(4 * 5 / row["seconds"], rel=0.01, abs=0.06)
        # the VLA trainer's clock counts hundredths of a second: a tiny model's step may read 0
        assert 0 <= int(min_ms) <= int(median_ms) <= 1e3 * row["seconds"]
        assert int(min_ms) > 0 or row["trainer"] == "vla_sft"
    for trainer in ("dynamics", "vla_sft"):
        one, two = (r for r in rows if r["trainer"] == trainer)
        assert one["ratio"] == 1.0 and two["ratio"] == pytest.approx(two["samples_per_s"] / one["samples_per_s"])
    # the runs were the benchmark's: logged at every step, no export, the 2-process run recorded as such
    record = json.loads((tmp_path / "work/vla_sft_2proc/summary.json").read_text())
    assert record["world_size"] == 2 and record["steps"] == 7
    config = yaml.safe_load((tmp_path / "work/dynamics_2proc/config.yaml").read_text())
    assert config["curriculum"] == ["3:4:7"] and config["num_threads"] == 1 and config["log_every"] == 1


@pytest.mark.parametrize("argv, message", [
    (["--processes", "2"], r"--processes must include 1"),
    (["--processes", "1,x"], r"--processes must be comma-separated integers"),
    (["--threads", "3"], r"--threads 3 and --batch-size 16 must split evenly over 2 processes"),
    (["--batch-size", "5"], r"must split evenly over 2 processes"),
    (["--trainers", "dynamics,ppo"], r"--trainers must name some of \['dynamics', 'vla_sft'\], got \['ppo'\]"),
    (["--steps", "4"], r"--steps must be >= 5 \(the median and min step need several\), got 4"),
    (["--warmup", "-1"], r"--warmup must be >= 0, got -1"),
    (["--unroll", "25"], r"--unroll 25 needs episodes longer than the synthetic ones"),
    (["--set", "dynamics:lr=1"], r"--set takes TRAINER.FIELD=VALUE"),
    (["--set", "dynamics.no_such_field=1"], r"dynamics config: Unknown config key\(s\) \['no_such_field'\]"),
    (["--set", "vla_sft.lr=-1"], r"vla_sft config: VLASFTConfig.lr must be > 0, got -1"),
    (["--device", "cuda:7"], r"Device 'cuda:7' is not available on this machine"),
    (["--device", "cpu", "--precision", "fp8"], r"Unknown precision 'fp8'"),
    (["--dynamics-config", "no/such.yaml"], r"--dynamics-config: .*no/such.yaml"),
])
def test_bad_arguments_stop_before_anything_runs(argv, message, tmp_path):
    with pytest.raises(SystemExit, match=message):
        bench.main([*argv, "--work-dir", str(tmp_path / "work")])
    assert not (tmp_path / "work").exists()


def test_bad_data_is_refused(tiny_recipes, tmp_path):
    with pytest.raises(SystemExit, match=r"--data: No dataset folder at"):
        bench.main([*tiny_recipes, "--data", str(tmp_path / "missing")])
    bench.write_synthetic_episodes(tmp_path / "big", 2, image_size=32)
    with pytest.raises(SystemExit, match=r"--data .* has 32x32 frames; the dynamics recipe takes 16x16"):
        bench.main([*tiny_recipes, "--data", str(tmp_path / "big")])


def test_the_timed_steps_are_those_after_the_last_warm_up_step(tmp_path):
    log = tmp_path / "metrics.jsonl"
    rows = [{"step": 0, "event": "start"}] + [{"step": s, "elapsed_s": 0.5 * s * s + 1} for s in range(1, 6)]
    log.write_text("\n".join(map(json.dumps, rows + [{"step": 5, "event": "end", "elapsed_s": 99}])))
    assert bench.step_seconds(log, "elapsed_s", 2, 3) == pytest.approx([2.5, 3.5, 4.5])
    assert bench.step_seconds(log, "elapsed_s", 0, 2) == pytest.approx([1.5, 1.5])  # from the loop's start
    with pytest.raises(SystemExit, match=r"has no 'elapsed_s' at step\(s\) \[6, 7\]"):
        bench.step_seconds(log, "elapsed_s", 2, 5)
