"""A tiny compact VLA for tests that need a frozen policy (16 px frames, one instruction)."""

import numpy as np
import torch


def tiny_vla(image_size: int = 16, object_head: bool = True):
    """A seeded, untrained ``VLAPolicy`` that reads ``image_size`` px frames and "move the square"."""
    from sitcom_gym.policies.tokenizer import ActionTokenizer, WordTokenizer
    from sitcom_gym.policies.vla import CompactVLA, VLAConfig, VLAPolicy

    torch.manual_seed(0)
    words = WordTokenizer.build(["move the square"], max_length=6)
    config = VLAConfig(image_size=image_size, patch_size=8, d_model=32, depth=1, heads=2, vocab_size=len(words),
                       max_words=6, keypoints=4, object_head=object_head)
    actions = np.random.default_rng(0).uniform(-0.05, 0.05, (200, 7))
    return VLAPolicy(CompactVLA(config), ActionTokenizer.fit(actions), words, seed=0)
