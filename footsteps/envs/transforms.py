"""Transforms stacked on the footstep env: the policy's observation and the weighted reward."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs.transforms import CatTensors, Transform


def ObservationAssembly(keys: Sequence[str], out_key: str = "observation") -> CatTensors:
    """Concatenate observation entries into the policy input, in the configured order.

    TorchRL's CatTensors sorts its keys by default; the order here is part of the policy's
    contract (and of its checkpoints), so it is kept as given. The entries stay in the
    tensordict for the decoder and for logging.
    """
    return CatTensors(in_keys=list(keys), out_key=out_key, del_keys=False, sort=False)


class WeightedRewardSum(Transform):
    """reward = sum_i w_i * reward_terms[i] (thesis Eq. 5.1), terms with zero weight skipped."""

    def __init__(self, weights: Mapping[str, float], out_key: str = "reward"):
        self.weights = {k: float(w) for k, w in weights.items() if float(w) != 0.0}
        if not self.weights:
            raise ValueError("reward: every term has weight 0; give at least one a weight")
        super().__init__(
            in_keys=[("reward_terms", k) for k in self.weights], out_keys=[out_key]
        )

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        terms = next_tensordict.get("reward_terms")
        total = sum(w * terms.get(k) for k, w in self.weights.items())
        next_tensordict.set(self.out_keys[0], total)
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase):
        return tensordict_reset

    def transform_reward_spec(self, reward_spec: Composite) -> Composite:
        terms = reward_spec["reward_terms"]
        missing = [k for k in self.weights if k not in terms.keys()]
        if missing:
            raise ValueError(f"reward terms {missing} are weighted but the env does not compute them")
        reward_spec[self.out_keys[0]] = Unbounded(
            (*reward_spec.shape, 1), dtype=torch.float32, device=reward_spec.device
        )
        return reward_spec


class JointTargetAffine(Transform):
    """Env joint targets = clip(offset + scale * policy action, -1, 1), legged_gym's convention.

    With the stand pose's targets as the offset, the policy's initial mean action (0) holds the
    stand pose instead of mid-range targets (arch.action_offset=stand). Like the decoder, it
    rewrites the action only on its way into the base env: the collected tensordict keeps the
    policy's own action, which PPO's log-probabilities need. The policy's action box is unchanged.
    """

    def __init__(self, offset: torch.Tensor, scale: float, action_key: str = "action"):
        super().__init__(in_keys=[], out_keys=[], in_keys_inv=[action_key], out_keys_inv=[action_key])
        if scale <= 0:
            raise ValueError(f"arch.action_scale must be > 0 (got {scale})")
        self.register_buffer("offset", torch.as_tensor(offset, dtype=torch.float32))
        self.scale = float(scale)

    def _inv_apply_transform(self, action: torch.Tensor) -> torch.Tensor:
        offset = self.offset.to(device=action.device, dtype=action.dtype)
        return (offset + self.scale * action).clamp(-1.0, 1.0)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase):
        return tensordict_reset
