"""benchmarks/world_model_speed.py on a tiny world model."""

import re

from benchmarks import world_model_speed


def test_a_tiny_run_prints_the_table_and_the_rollout_times(tiny_world_model, capsys):
    world_model_speed.main(["--checkpoint", str(tiny_world_model(16)), "--threads", "1", "--repeats", "5",
                            "--horizon", "2"])
    lines = capsys.readouterr().out.splitlines()
    per_frame = re.search(r"16x16 frames, ([\d.]+) MFLOP per imagined frame", "\n".join(lines))
    assert per_frame and float(per_frame.group(1)) > 0
    rows = [line for line in lines if re.match(r"\| \d+ \|", line)]
    assert [row.split("|")[1].strip() for row in rows] == ["1", "5", "25"]
    assert lines[-1].startswith("WorldModelEnv horizon-2 rollout, median (min): n=1: ")
    assert "n=5: " in lines[-1] and "n=25: " in lines[-1] and "time(n=25)/time(n=1) of the medians" in lines[-1]


def test_flops_per_frame_are_counted():
    from sitcom_gym.world_model import ConvDynamicsModel, ConvFiLMConfig

    model = ConvDynamicsModel(ConvFiLMConfig(image_size=16, patch_size=8, channels=8,
                                             encoder_blocks=1, middle_blocks=1, decoder_blocks=1, cond_dim=8))
    assert world_model_speed.flops_per_frame(model) > 0


def test_the_profile_lists_every_layer_and_an_unknown_device_is_refused(tiny_world_model, capsys):
    import pytest

    world_model_speed.main(["--checkpoint", str(tiny_world_model(16)), "--threads", "1", "--repeats", "5",
                            "--horizon", "2", "--profile"])
    lines = capsys.readouterr().out.splitlines()
    start = lines.index("| layer | ms | share | GFLOP | GFLOP/s |")
    names = [line.split("|")[1].strip() for line in lines[start + 2:] if line.startswith("| ")]
    assert {"stem", "encoder.0.conv1", "down", "up", "head", "(rest)"} <= set(names)
    assert "arm painter (envs.arm_painter renders)" not in names  # the tiny model paints no arm
    with pytest.raises(ValueError, match=r"Device 'cuda:99' is not available on this machine; available: cpu"):
        world_model_speed.main(["--device", "cuda:99"])


def test_bf16_steps_and_reports_how_far_it_is_from_fp32(tiny_world_model, capsys):
    world_model_speed.main(["--checkpoint", str(tiny_world_model(16)), "--threads", "1", "--repeats", "5",
                            "--horizon", "2", "--precision", "bf16"])
    out = capsys.readouterr().out
    assert "device cpu, precision bf16" in out
    difference = re.search(r"bf16 against fp32: largest difference ([\d.]+) of 255 in a predicted pixel", out)
    assert difference and 0 <= float(difference.group(1)) < 255
