"""The shared catalog: seed splits and the training-seed guard."""

import subprocess
import sys

import pytest

from sitcom_gym import catalog


def test_seed_splits_partition_the_seeds():
    assert [catalog.seed_split(s) for s in (0, 89_999, 90_000, 99_999, 100_000, 10**9)] == [
        "training", "training", "validation", "validation", "evaluation", "evaluation"]
    assert catalog.TRAINING_SEEDS.stop == catalog.VALIDATION_SEEDS.start == catalog.VALIDATION_SEED_START
    assert catalog.VALIDATION_SEEDS.stop == catalog.EVALUATION_SEED_START
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises(ValueError):
            catalog.seed_split(bad)


def test_check_training_seeds_refuses_ranges_reaching_validation_or_evaluation():
    catalog.check_training_seeds(0, 89_999, "ok")
    with pytest.raises(ValueError, match=r"collect.*85000\.\.90000.*validation"):
        catalog.check_training_seeds(85_000, 90_000, "collect")
    with pytest.raises(ValueError, match=r"100000\.\.100004.*evaluation"):
        catalog.check_training_seeds(100_000, 100_004, "trainer")
    with pytest.raises(ValueError, match="empty"):
        catalog.check_training_seeds(5, 4, "x")
    with pytest.raises(ValueError, match=">= 0"):
        catalog.check_training_seeds(-1, 4, "x")


def test_check_training_episodes():
    catalog.check_training_episodes([0, 5, None, 89_999], "data")
    with pytest.raises(ValueError, match=r"data: 2 episode\(s\).*seed 90000, largest 100003"):
        catalog.check_training_episodes([3, 100_003, 90_000], "data")


def test_catalog_imports_nothing_heavy():
    code = ("import sys, sitcom_gym.catalog; "
            "print(sorted(m for m in ('torch', 'mujoco', 'torchrl') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_the_catalog_names_every_shipped_checkpoint_the_pipeline_installs():
    from pathlib import Path

    import yaml

    names = {*catalog.SHIPPED_POLICIES.values(), *catalog.SHIPPED_WORLD_MODELS.values(), catalog.SHIPPED_REWARD_MODEL,
             catalog.SHIPPED_REWARD_RANKER}
    assert names == {p.name for p in catalog.CHECKPOINT_DIR.glob("*.pt")}
    recipe = yaml.safe_load((Path(__file__).resolve().parents[1] / "configs" / "pipeline.yaml").read_text())
    assert names == {entry["name"] for entry in recipe["install"]["checkpoints"]}
