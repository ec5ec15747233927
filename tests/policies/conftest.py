"""Fixtures for the policy tests: a tiny compact VLA."""

import numpy as np
import pytest


@pytest.fixture
def tiny_vla():
    import torch

    from sitcom_gym.policies.tokenizer import ActionTokenizer, WordTokenizer
    from sitcom_gym.policies.vla import CompactVLA, VLAConfig, VLAPolicy

    torch.manual_seed(0)
    words = WordTokenizer.build(["put carrot on plate", "stack the green block on the yellow block"], max_length=8)
    config = VLAConfig(image_size=64, patch_size=16, d_model=32, depth=1, heads=2, vocab_size=len(words), max_words=8,
                       keypoints=4)
    actions = np.random.default_rng(0).uniform(-0.05, 0.05, (200, 7))
    actions[:, 6] = np.sign(actions[:, 6])
    return VLAPolicy(CompactVLA(config), ActionTokenizer.fit(actions), words, seed=0)
