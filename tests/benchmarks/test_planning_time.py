"""benchmarks/planning_time.py: which world model a run times."""

import pytest
import torch

from benchmark_loader import load_benchmark


def test_world_model_is_a_shipped_name_the_untrained_twin_or_a_checkpoint(tmp_path):
    from sitcom_gym.checkpoint_io import save_checkpoint
    from sitcom_gym.world_model.dynamics import ConvDynamicsModel, DynamicsConfig

    bench = load_benchmark("planning_time")
    shipped, label = bench.build_world_model("finetuned")
    assert label == "shipped 'finetuned'"
    untrained, label = bench.build_world_model("untrained")
    assert untrained.config == shipped.config and label.startswith("untrained")
    candidate = ConvDynamicsModel(DynamicsConfig(arch="conv_film", image_size=16, patch_size=8, channels=8,
                                                 encoder_blocks=1, middle_blocks=1, decoder_blocks=1, cond_dim=8))
    torch.nn.init.normal_(candidate.head.weight)
    save_checkpoint(tmp_path / "candidate.pt", candidate.checkpoint_state())
    loaded, label = bench.build_world_model(str(tmp_path / "candidate.pt"))
    assert label == str(tmp_path / "candidate.pt") and loaded.config == candidate.config
    torch.testing.assert_close(loaded.head.weight, candidate.head.weight)
    with pytest.raises(FileNotFoundError):
        bench.build_world_model(str(tmp_path / "missing.pt"))
