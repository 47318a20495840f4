"""The frozen MoCapAct low-level decoder: (proprioception, latent z) -> 56 joint targets."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from .checkpoint import DecoderCheckpoint, load_decoder_checkpoint, normalization_std

__all__ = ["MocapActDecoder", "load_decoder"]


class MocapActDecoder(nn.Module):
    """MoCapAct's ``action_decoder`` with its observation normalization, frozen.

    ``forward(proprio, z)`` returns the deterministic mean of the decoder's Gaussian,
    clipped to [-1, 1] as MoCapAct's ``EmbedToActionVecWrapper`` does before stepping.
    ``proprio`` is the 205 raw values of ``obs_keys`` concatenated in that order.
    """

    def __init__(self, checkpoint: DecoderCheckpoint):
        super().__init__()
        self.embed_size = checkpoint.embed_size
        self.proprio_size = checkpoint.proprio_size
        self.action_size = checkpoint.action_size
        self.obs_keys = checkpoint.obs_keys
        self.obs_sizes = checkpoint.obs_sizes
        self.checkpoint_path = checkpoint.path

        mean = torch.cat([checkpoint.obs_mean[key] for key in checkpoint.obs_keys])
        std = normalization_std(torch.cat([checkpoint.obs_var[key] for key in checkpoint.obs_keys]))
        self.register_buffer("obs_mean", mean)
        self.register_buffer("obs_inv_std", 1.0 / std)

        self.mlp = _build_mlp(checkpoint)
        self.mlp.load_state_dict(checkpoint.state_dict)
        self.requires_grad_(False)
        self.eval()

    @classmethod
    def from_checkpoint(cls, path: str | Path) -> MocapActDecoder:
        return cls(load_decoder_checkpoint(path))

    def train(self, mode: bool = True) -> MocapActDecoder:
        # Frozen part of the environment: stays in eval mode whatever its parent does.
        return super().train(False)

    def normalize(self, proprio: torch.Tensor) -> torch.Tensor:
        return (proprio - self.obs_mean) * self.obs_inv_std

    def forward(self, proprio: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        if proprio.shape[-1] != self.proprio_size or z.shape[-1] != self.embed_size:
            raise ValueError(
                f"MocapActDecoder expects proprio [..., {self.proprio_size}] and z "
                f"[..., {self.embed_size}], got {tuple(proprio.shape)} and {tuple(z.shape)}"
            )
        features = torch.cat([self.normalize(proprio), z], dim=-1)
        return self.mlp(features).clamp(-1.0, 1.0)


def _build_mlp(checkpoint: DecoderCheckpoint) -> nn.Sequential:
    """Same sequence as MoCapAct's create_mlp, so indices match layout.mlp_module_index."""
    activation = getattr(nn, checkpoint.activation)
    modules: list[nn.Module] = []
    in_size = checkpoint.input_size
    for hidden in checkpoint.hidden_sizes:
        modules.append(nn.Linear(in_size, hidden))
        if checkpoint.layer_norm:
            modules.append(nn.LayerNorm(hidden))
        modules.append(activation())
        in_size = hidden
    modules.append(nn.Linear(in_size, checkpoint.action_size))
    if checkpoint.squash_output:
        modules.append(nn.Tanh())
    return nn.Sequential(*modules)


def load_decoder(path: str | Path) -> MocapActDecoder:
    """Load a MoCapAct NpmpPolicy ``.ckpt`` as a frozen :class:`MocapActDecoder`."""
    return MocapActDecoder.from_checkpoint(path)
