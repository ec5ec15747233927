"""Architectures of the dynamics model: one config dataclass each, stored in every checkpoint.

* :class:`ConvFiLMConfig` (``"conv_film"``): the convolutional U-Net of the shipped
  ``dynamics_finetuned.pt``, the world model planning uses.
* :class:`PatchTransformerConfig` (``"patch_transformer"``): the encoder-decoder patch
  transformer of the paper (Section 3.1), the shipped ``dynamics_base.pt``.

Each config names its architecture in the class variable ``arch``; :data:`ARCHITECTURES` maps
the names to the config classes. Nothing here imports torch.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar, Union

ARM_DOMAINS = ("sim", "bridge")  # envs.scene.DOMAINS, named here so a config validates without MuJoCo


def _check_frame_grid(config) -> None:
    if config.image_size <= 0 or config.patch_size <= 0 or config.image_size % config.patch_size:
        raise ValueError(f"image_size {config.image_size} must be a positive multiple of patch_size "
                         f"{config.patch_size}.")


@dataclasses.dataclass
class PatchTransformerConfig:
    """The patch transformer: the encoder reads the frame's patches plus one action and one state
    token; the decoder predicts a per-patch residual gated by a per-pixel mask, and a state delta."""

    arch: ClassVar[str] = "patch_transformer"
    image_size: int = 64  # square frames, pixels per side
    patch_size: int = 8
    dim: int = 96
    heads: int = 4
    encoder_layers: int = 2
    decoder_layers: int = 2
    mlp_ratio: int = 2

    def validate(self) -> None:
        """Raises ValueError naming the first inconsistent field."""
        _check_frame_grid(self)
        if self.dim % self.heads:
            raise ValueError(f"dim {self.dim} must be divisible by heads {self.heads}.")
        if min(self.encoder_layers, self.decoder_layers, self.mlp_ratio) < 1:
            raise ValueError(f"encoder_layers, decoder_layers and mlp_ratio must be >= 1, got {self.encoder_layers}, "
                             f"{self.decoder_layers}, {self.mlp_ratio}.")


@dataclasses.dataclass
class ConvFiLMConfig:
    """The conv U-Net: space-to-depth by ``patch_size``, one stage at that resolution and one at half
    of it, every residual block modulated (FiLM) by the normalised state and action."""

    arch: ClassVar[str] = "conv_film"
    image_size: int = 64  # square frames, pixels per side
    patch_size: int = 4  # the space-to-depth factor
    channels: int = 48  # width of the full-resolution stage; the half-resolution stage has twice as many
    encoder_blocks: int = 1  # residual blocks before downsampling
    middle_blocks: int = 3  # residual blocks at half resolution
    decoder_blocks: int = 2  # residual blocks after upsampling (modulated by the predicted state)
    cond_dim: int = 128  # width of the (state, action) conditioning vector
    # the visual domain whose arm, rendered at the predicted state (envs.arm_painter), is an input of
    # the decoder and is blended in by a learned gate (the network still draws the frame); "" = none
    arm_input: str = ""
    # a frame of the static scene (the per-pixel median of the training frames, set by the trainer)
    # that the encoder reads beside the input frame and a learned per-pixel gate composites
    background: bool = False
    # the (state, action) condition also reads the previous action and the state change it caused
    # (world_model.history.previous_step), so the model can follow the controller's lag
    history: bool = False
    # with history: width of an MLP that predicts the end effector's next pose from the state, the
    # action and the whole history (with the controller target's offset); 0 = the frame's state head
    proprio_hidden: int = 0

    def validate(self) -> None:
        """Raises ValueError naming the first inconsistent field."""
        _check_frame_grid(self)
        if (self.image_size // self.patch_size) % 2:
            raise ValueError(f"conv_film halves the {self.image_size // self.patch_size}-cell grid "
                             f"(image_size / patch_size): it must be even.")
        if self.channels < 8 or self.channels % 8 or self.cond_dim < 1:
            raise ValueError(f"channels must be a multiple of 8 (got {self.channels}) and cond_dim >= 1 "
                             f"(got {self.cond_dim}).")
        if min(self.encoder_blocks, self.middle_blocks, self.decoder_blocks) < 0:
            raise ValueError(f"encoder_blocks, middle_blocks and decoder_blocks must be >= 0, got "
                             f"{self.encoder_blocks}, {self.middle_blocks}, {self.decoder_blocks}.")
        if self.arm_input and self.arm_input not in ARM_DOMAINS:
            raise ValueError(f"arm_input must be '' or a visual domain of {ARM_DOMAINS}, got {self.arm_input!r}.")
        if self.proprio_hidden < 0 or (self.proprio_hidden and not self.history):
            raise ValueError(f"proprio_hidden must be 0, or > 0 for a model with history; got "
                             f"{self.proprio_hidden} with history {self.history}.")


ArchitectureConfig = Union[ConvFiLMConfig, PatchTransformerConfig]
ARCHITECTURES: dict[str, type] = {cls.arch: cls for cls in (ConvFiLMConfig, PatchTransformerConfig)}


def architecture_config(arch: str, values: dict) -> ArchitectureConfig:
    """The validated config of architecture ``arch`` from a complete dict of its fields.

    Raises:
        ValueError: an unknown architecture, a missing or unknown field, or an invalid value.
    """
    if arch not in ARCHITECTURES:
        raise ValueError(f"Unknown dynamics architecture {arch!r}; choose one of {sorted(ARCHITECTURES)}.")
    cls = ARCHITECTURES[arch]
    names = {f.name for f in dataclasses.fields(cls)}
    missing, unknown = sorted(names - set(values)), sorted(set(values) - names)
    if missing or unknown:
        raise ValueError(f"A {arch} config needs exactly the fields {sorted(names)}; missing {missing}, "
                         f"unknown {unknown}.")
    config = cls(**values)
    config.validate()
    return config
