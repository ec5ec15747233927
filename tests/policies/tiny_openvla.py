"""Writes a tiny OpenVLA-style checkpoint folder (remote code + weights), for the adapter test.

The folder mirrors what ``openvla/openvla-7b`` holds: ``config.json`` with an ``auto_map``
naming ``AutoModelForVision2Seq`` and ``AutoProcessor`` classes in Python files beside it,
a model with ``predict_action(..., unnorm_key, do_sample, temperature)`` that generates 7
action tokens over 256 bins and un-normalises them with per-dataset statistics.
"""

import json
from pathlib import Path

CONFIGURATION = '''
from transformers import PretrainedConfig


class TinyVLAConfig(PretrainedConfig):
    model_type = "tiny_openvla"

    def __init__(self, hidden=16, n_bins=256, norm_stats=None, **kwargs):
        self.hidden, self.n_bins = hidden, n_bins
        self.norm_stats = norm_stats or {}
        super().__init__(**kwargs)
'''

MODELING = '''
import numpy as np
import torch
from torch import nn
from transformers import PreTrainedModel

from .configuration_tiny import TinyVLAConfig


class TinyOpenVLA(PreTrainedModel):
    config_class = TinyVLAConfig
    _no_split_modules = []

    def __init__(self, config):
        super().__init__(config)
        self.embed = nn.Embedding(64, config.hidden)
        self.pixels = nn.Linear(3, config.hidden)
        self.heads = nn.Linear(config.hidden, 7 * config.n_bins)
        self.post_init()

    def predict_action(self, input_ids=None, pixel_values=None, unnorm_key=None, do_sample=False,
                       temperature=1.0, **kwargs):
        feature = self.embed(input_ids).mean(1) + self.pixels(pixel_values.mean((2, 3)))
        logits = self.heads(feature).reshape(-1, 7, self.config.n_bins)[0]
        if do_sample:
            tokens = torch.multinomial(torch.softmax(logits / temperature, -1), 1)[:, 0]
        else:
            tokens = logits.argmax(-1)
        stats = self.config.norm_stats[unnorm_key]["action"]
        low, high = np.array(stats["q01"]), np.array(stats["q99"])
        unit = (tokens.numpy() + 0.5) / self.config.n_bins * 2 - 1
        return 0.5 * (unit + 1) * (high - low) + low
'''

PROCESSING = '''
import numpy as np
import torch


class TinyProcessor:
    """processor(prompt, image) -> {input_ids, pixel_values}, like PrismaticProcessor."""

    @classmethod
    def from_pretrained(cls, path, **kwargs):
        return cls()

    @classmethod
    def register_for_auto_class(cls, auto_class="AutoProcessor"):
        """transformers calls this on remote-code processors."""

    def __call__(self, text, image):
        ids = torch.tensor([[ord(c) % 64 for c in text]])
        pixels = torch.from_numpy(np.asarray(image, dtype=np.float32) / 255.0).permute(2, 0, 1)[None]
        return {"input_ids": ids, "pixel_values": pixels}
'''


def write_tiny_openvla(folder) -> Path:
    """Builds the model with random weights and saves it with its remote code into ``folder``."""
    import importlib.util
    import sys

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in (("configuration_tiny.py", CONFIGURATION), ("modeling_tiny.py", MODELING),
                       ("processing_tiny.py", PROCESSING)):
        (folder / name).write_text(text)
    (folder / "__init__.py").write_text("")
    package = "tiny_openvla_build"
    spec = importlib.util.spec_from_file_location(package, folder / "__init__.py", submodule_search_locations=[str(folder)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[package] = module
    spec.loader.exec_module(module)
    from importlib import import_module

    config_module = import_module(f"{package}.configuration_tiny")
    model_module = import_module(f"{package}.modeling_tiny")
    stats = {"bridge_orig": {"action": {"q01": [-0.05] * 6 + [-1.0], "q99": [0.05] * 6 + [1.0]}}}
    config = config_module.TinyVLAConfig(norm_stats=stats)
    config.auto_map = {"AutoConfig": "configuration_tiny.TinyVLAConfig",
                       "AutoModelForVision2Seq": "modeling_tiny.TinyOpenVLA"}
    model_module.TinyOpenVLA(config).save_pretrained(folder)
    (folder / "processor_config.json").write_text(json.dumps(
        {"processor_class": "TinyProcessor", "auto_map": {"AutoProcessor": "processing_tiny.TinyProcessor"}}))
    (folder / "__init__.py").unlink()
    for name in list(sys.modules):
        if name.startswith(package):
            del sys.modules[name]
    return folder
