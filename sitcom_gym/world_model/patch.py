"""The ``"patch_transformer"`` dynamics model (paper, Section 3.1; the shipped ``dynamics_base.pt``).

An encoder-decoder transformer over image patches. The encoder reads the current frame's patches
plus one action and one state token; the decoder starts from the patch embeddings, cross-attends
to the encoder memory and predicts a per-patch residual, gated by a per-pixel mask, and a state
delta.
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import nn

from sitcom_gym.catalog import ACTION_DIM, STATE_DIM
from sitcom_gym.world_model.config import PatchTransformerConfig
from sitcom_gym.world_model.dynamics import DynamicsModel


class PatchDynamicsModel(DynamicsModel):
    """Encoder-decoder patch transformer predicting the next frame and proprio state.

    Args: as :class:`~sitcom_gym.world_model.dynamics.DynamicsModel`, with a
    :class:`~sitcom_gym.world_model.config.PatchTransformerConfig` (default: its defaults).
    """

    def __init__(self, config: PatchTransformerConfig | None = None, action_scale: Sequence[float] | None = None,
                 state_mean: Sequence[float] | None = None, state_std: Sequence[float] | None = None):
        config = config or PatchTransformerConfig()
        if not isinstance(config, PatchTransformerConfig):
            raise TypeError(f"PatchDynamicsModel needs a PatchTransformerConfig, got {type(config).__name__}.")
        super().__init__(config, action_scale, state_mean, state_std)
        p, d = config.patch_size, config.dim
        self.grid = config.image_size // p
        self.num_patches = self.grid * self.grid
        patch_dim = 3 * p * p

        self.patch_embed = nn.Linear(patch_dim, d)
        self.pos_embed = nn.Parameter(torch.randn(1, self.num_patches, d) * 0.02)
        self.action_embed = nn.Sequential(nn.Linear(ACTION_DIM, d), nn.GELU(), nn.Linear(d, d))
        self.state_embed = nn.Sequential(nn.Linear(STATE_DIM, d), nn.GELU(), nn.Linear(d, d))
        self.type_embed = nn.Parameter(torch.randn(1, 2, d) * 0.02)  # action token, state token

        def layer(kind):
            return kind(d, config.heads, dim_feedforward=config.mlp_ratio * d, dropout=0.0,
                        activation="gelu", batch_first=True, norm_first=True)

        self.encoder = nn.TransformerEncoder(layer(nn.TransformerEncoderLayer), config.encoder_layers,
                                             norm=nn.LayerNorm(d), enable_nested_tensor=False)
        self.decoder = nn.TransformerDecoder(layer(nn.TransformerDecoderLayer), config.decoder_layers,
                                             norm=nn.LayerNorm(d))
        self.state_query = nn.Parameter(torch.randn(1, 1, d) * 0.02)
        self.patch_head = nn.Linear(d, patch_dim)
        self.state_head = nn.Linear(d, STATE_DIM)
        # Start as the identity map (zero residual): the first gradient steps learn motion.
        for head in (self.patch_head, self.state_head):
            nn.init.zeros_(head.weight)
            nn.init.zeros_(head.bias)
        self.mask_head = nn.Linear(d, p * p)  # one gate per pixel, all channels
        nn.init.constant_(self.mask_head.bias, -3.0)  # mostly closed at the start (m ~ 0.05)

    def forward(self, frames: torch.Tensor, state: torch.Tensor, action: torch.Tensor,
                history: torch.Tensor | None = None):
        """One step on float frames, unclamped (see ``DynamicsModel``); ``history`` is not read."""
        b = frames.shape[0]
        patches = self._patchify(frames)  # (B, N, 3 p p)
        tokens = self.patch_embed(patches * 2.0 - 1.0) + self.pos_embed
        norm_state, norm_action = self._normalised_inputs(state, action)
        act = self.action_embed(norm_action).unsqueeze(1)  # (B, 1, d)
        st = self.state_embed(norm_state).unsqueeze(1)
        memory = self.encoder(torch.cat([tokens, act + self.type_embed[:, :1], st + self.type_embed[:, 1:]], dim=1))
        queries = torch.cat([tokens + act, self.state_query.expand(b, -1, -1) + act + st], dim=1)
        out = self.decoder(queries, memory)
        residual = self.patch_head(out[:, : self.num_patches])
        mask = torch.sigmoid(self.mask_head(out[:, : self.num_patches]))  # (B, N, p p)
        residual = residual * mask.repeat(1, 1, 3)  # patch vectors are channel-major (c, p, p)
        next_frames = self._unpatchify(patches + residual)
        next_state = state + self.state_head(out[:, self.num_patches]) * self.state_std
        return next_frames, next_state

    def _patchify(self, frames: torch.Tensor) -> torch.Tensor:
        self._check_frame_size(frames)
        b, c = frames.shape[:2]
        p, g = self.config.patch_size, self.grid
        x = frames.reshape(b, c, g, p, g, p).permute(0, 2, 4, 1, 3, 5)
        return x.reshape(b, g * g, c * p * p)

    def _unpatchify(self, patches: torch.Tensor) -> torch.Tensor:
        b = patches.shape[0]
        p, g = self.config.patch_size, self.grid
        x = patches.reshape(b, g, g, 3, p, p).permute(0, 3, 1, 4, 2, 5)
        return x.reshape(b, 3, g * p, g * p)
