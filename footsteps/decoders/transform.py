"""TorchRL transform that puts the frozen MoCapAct decoder inside the environment.

The policy acts in latent space: the transformed env's ``"action"`` is a Bounded box
``[-max_latent, max_latent]^embed_size``. Before each base-env step the transform
decodes (proprioception, clipped latent) into the 56 joint targets the base env needs.

Bookkeeping (TorchRL 0.14): ``TransformedEnv._step`` runs ``transform.inv`` on a
shallow clone of the step tensordict, so writing the joint targets under ``"action"``
only changes what the base env receives. The tensordict the collector keeps still holds
the policy's own, unclipped latent under ``"action"``, which is what PPO's log-prob
needs. The latent is clipped to the box only for decoding (as stable-baselines3 clips
actions before MoCapAct's ``EmbedToActionVecWrapper`` decodes them).

Proprioception: in ``_call``/``_reset`` (the base env's raw output, when this transform
comes first in the Compose) the nine decoder observables are concatenated into
``"decoder_proprio"`` [..., 205], so later observation transforms (normalization in
place, concatenation deleting keys) cannot change what the decoder sees. With
``proprio_key=None`` the raw keys are read from the step tensordict instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite, TensorSpec, Unbounded
from torchrl.envs.transforms import Transform

from .checkpoint import DecoderCheckpoint
from .decoder import MocapActDecoder

__all__ = ["LowLevelDecoder"]


class LowLevelDecoder(Transform):
    """Latent action -> MoCapAct decoder -> joint-target action of the base env.

    Args:
        decoder: a :class:`MocapActDecoder` or the :class:`DecoderCheckpoint` to build one.
        max_latent: per-element bound of the latent action box (MoCapAct/thesis: 3.0).
        action_key: the action entry, latent on the policy side, targets on the env side.
        proprio_key: where the raw decoder input is kept between steps (None: read the
            observation keys at step time).
        observation_keys: env keys for the decoder's observables, in the decoder's order;
            default: the checkpoint keys without their ``"walker/"`` prefix.
    """

    def __init__(
        self,
        decoder: MocapActDecoder | DecoderCheckpoint,
        max_latent: float = 3.0,
        action_key: str = "action",
        proprio_key: str | None = "decoder_proprio",
        observation_keys: Sequence[str] | None = None,
    ):
        if isinstance(decoder, DecoderCheckpoint):
            decoder = MocapActDecoder(decoder)
        if max_latent <= 0:
            raise ValueError(f"max_latent must be positive, got {max_latent}")
        if observation_keys is None:
            observation_keys = [key.removeprefix("walker/") for key in decoder.obs_keys]
        if len(observation_keys) != len(decoder.obs_sizes):
            raise ValueError(
                f"observation_keys has {len(observation_keys)} keys, the decoder reads "
                f"{len(decoder.obs_sizes)}: {list(decoder.obs_keys)}"
            )
        super().__init__(
            in_keys=list(observation_keys),
            out_keys=[proprio_key] if proprio_key is not None else [],
            in_keys_inv=[action_key],
            out_keys_inv=[action_key],
        )
        # Not a registered submodule: the frozen weights come from the checkpoint file,
        # so they stay out of env.state_dict() (which then holds only trainable state,
        # e.g. observation statistics). _apply still moves them with .to(...).
        self.__dict__["decoder"] = decoder
        self.max_latent = float(max_latent)
        self.action_key = action_key
        self.proprio_key = proprio_key
        self._env_action_dtype: torch.dtype | None = None

    @classmethod
    def from_checkpoint(cls, path: str | Path, **kwargs) -> LowLevelDecoder:
        return cls(MocapActDecoder.from_checkpoint(path), **kwargs)

    def _apply(self, fn, recurse: bool = True):
        self.decoder._apply(fn)
        return super()._apply(fn, recurse)

    @property
    def embed_size(self) -> int:
        return self.decoder.embed_size

    # --- specs ------------------------------------------------------------------------

    def transform_action_spec(self, action_spec: TensorSpec) -> TensorSpec:
        if not isinstance(action_spec, Composite):
            return self._latent_spec(action_spec)
        action_spec = action_spec.clone()
        if self.action_key not in action_spec.keys(True, True):
            raise KeyError(
                f"LowLevelDecoder: the base env has no action {self.action_key!r} "
                f"(actions: {list(action_spec.keys(True, True))})"
            )
        action_spec[self.action_key] = self._latent_spec(action_spec[self.action_key])
        return action_spec

    def _latent_spec(self, joint_spec: TensorSpec) -> Bounded:
        if joint_spec.shape[-1:] != (self.decoder.action_size,):
            raise ValueError(
                f"LowLevelDecoder: the base env's {self.action_key!r} has shape "
                f"{tuple(joint_spec.shape)}, the decoder outputs {self.decoder.action_size} joint targets"
            )
        self._env_action_dtype = joint_spec.dtype
        return Bounded(
            low=-self.max_latent,
            high=self.max_latent,
            shape=(*joint_spec.shape[:-1], self.embed_size),
            dtype=joint_spec.dtype,
            device=joint_spec.device,
        )

    def transform_observation_spec(self, observation_spec: TensorSpec) -> TensorSpec:
        leaf_shape = self._check_observation_spec(observation_spec)
        if self.proprio_key is None:
            return observation_spec
        observation_spec = observation_spec.clone()
        observation_spec[self.proprio_key] = Unbounded(
            shape=(*leaf_shape[:-1], self.decoder.proprio_size),
            dtype=self.decoder.obs_mean.dtype,
            device=observation_spec.device,
        )
        return observation_spec

    def _check_observation_spec(self, observation_spec: Composite) -> torch.Size:
        keys = set(observation_spec.keys(True, True))
        missing = [key for key in self.in_keys if key not in keys]
        if missing:
            raise KeyError(f"LowLevelDecoder: the env has no observation {missing} (it has {sorted(map(str, keys))})")
        for key, size in zip(self.in_keys, self.decoder.obs_sizes):
            shape = observation_spec[key].shape
            if shape[-1:] != (size,):
                raise ValueError(
                    f"LowLevelDecoder: observation {key!r} has shape {tuple(shape)}, the decoder expects [..., {size}]"
                )
        return observation_spec[self.in_keys[0]].shape

    # --- forward: keep the raw decoder input ------------------------------------------

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        if self.proprio_key is not None:
            next_tensordict.set(self.proprio_key, self._proprio_from_observations(next_tensordict))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict)

    def _proprio_from_observations(self, tensordict: TensorDictBase) -> torch.Tensor:
        parts = []
        for key in self.in_keys:
            value = tensordict.get(key, None)
            if value is None:
                raise KeyError(
                    f"LowLevelDecoder: observation {key!r} is missing; put LowLevelDecoder before "
                    "transforms that rename or delete the decoder's observations"
                )
            parts.append(value.to(self.decoder.obs_mean.dtype))
        return torch.cat(parts, dim=-1)

    # --- inverse: latent -> joint targets ---------------------------------------------

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        latent = tensordict.get(self.action_key, None)
        if latent is None:
            raise KeyError(f"LowLevelDecoder: no latent action {self.action_key!r} in the step tensordict")
        if self.proprio_key is not None and self.proprio_key in tensordict.keys():
            proprio = tensordict.get(self.proprio_key)
        else:
            proprio = self._proprio_from_observations(tensordict)
        return tensordict.set(self.action_key, self.decode(proprio, latent))

    def decode(self, proprio: torch.Tensor, latent: torch.Tensor) -> torch.Tensor:
        """Joint targets in [-1, 1] for raw proprioception and a (clipped) latent."""
        reference = self.decoder.obs_mean
        z = latent.clamp(-self.max_latent, self.max_latent)
        with torch.no_grad():
            targets = self.decoder(proprio.to(reference), z.to(reference))
        return targets.to(device=latent.device, dtype=self._env_action_dtype or latent.dtype)

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(embed_size={self.embed_size}, max_latent={self.max_latent}, "
            f"checkpoint={str(self.decoder.checkpoint_path)!r})"
        )
