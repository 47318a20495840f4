"""Transforms stacked on the footstep env: the policy's observation and the weighted reward."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs.transforms import CatTensors, Transform


def ObservationAssembly(keys: Sequence[str], out_key: str = "observation") -> CatTensors:
    """Concatenate observation entries into the policy input, in the configured order.

    TorchRL's CatTensors sorts its keys by default; the order here is part of the policy's
    contract (and of its checkpoints), so it is kept as given. The entries stay in the
    tensordict for the decoder and for logging.
    """
    return CatTensors(in_keys=list(keys), out_key=out_key, del_keys=False, sort=False)


class WeightedRewardSum(Transform):
    """reward = sum_i w_i * reward_terms[i] (thesis Eq. 5.1), terms with zero weight skipped.

    `ramp_frames` {term: frames > 0}: that term's weight grows linearly from 0 to w_i over the
    first `frames` collected frames, read from `frames()` (the base env's curriculum_frames,
    which FootstepEnv.set_progress keeps current): w_i * min(1, frames() / ramp).
    """

    def __init__(
        self,
        weights: Mapping[str, float],
        out_key: str = "reward",
        ramp_frames: Mapping[str, int] | None = None,
        frames: Callable[[], float] | None = None,
    ):
        self.weights = {k: float(w) for k, w in weights.items() if float(w) != 0.0}
        if not self.weights:
            raise ValueError("reward: every term has weight 0; give at least one a weight")
        self.ramp_frames = {k: int(f) for k, f in (ramp_frames or {}).items() if int(f) > 0 and k in self.weights}
        if self.ramp_frames and frames is None:
            raise ValueError("WeightedRewardSum: ramped weights need `frames`, the frame count")
        self._frames = frames
        super().__init__(in_keys=[("reward_terms", k) for k in self.weights], out_keys=[out_key])

    def current_weights(self) -> dict[str, float]:
        """Each term's weight now (the ramped ones scaled by their progress)."""
        if not self.ramp_frames:
            return dict(self.weights)
        frames = float(self._frames())
        return {
            k: w * min(1.0, frames / self.ramp_frames[k]) if k in self.ramp_frames else w
            for k, w in self.weights.items()
        }

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        terms = next_tensordict.get("reward_terms")
        total = sum(w * terms.get(k) for k, w in self.current_weights().items())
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


ACTION_MAPS = ("affine", "asymmetric")
MEAN_ACTION_KEY = "action_mean"  # the policy's mean action as joint targets, for the env only


class JointTargetAffine(Transform):
    """Env joint targets from the policy's action a (arch=simple), legged_gym's convention.

    map "affine": clip(offset + scale * a, -1, 1). With the stand pose's targets as the offset,
    the policy's initial mean action (0) holds the stand pose instead of mid-range targets
    (arch.action_offset=stand). Where a stand target sits near a joint limit (the knees at
    -0.985), the side of a towards that limit is clipped: about half of the samples.
    map "asymmetric": offset + scale * a * (1 - offset) for a > 0 and offset + scale * a *
    (1 + offset) for a < 0, with a clipped to [-1, 1] first: each side of the offset is scaled
    up to its own limit, so a in [-1, 1] reaches [offset - scale (1 + offset), offset + scale
    (1 - offset)] within the joint range and no sample inside the policy's box is clipped. A
    stand target at a limit itself (9 of the 56: arm joints whose static torque exceeds the
    servo's, so stand_hold_targets clips them to +-1) would leave that side no room at all, so
    the asymmetric map centres on the offset moved `margin` (0.01) inside the range (the knees'
    -0.985 stay; a zero action holds the stand pose as long as the affine map: 76 steps). With
    offset zero both maps are the same.

    Like the decoder, it rewrites the action only on its way into the base env: the collected
    tensordict keeps the policy's own action, which PPO's log-probabilities need. The policy's
    action box is unchanged. With `map_mean`, the policy's mean ("loc", when present) is mapped
    the same way into MEAN_ACTION_KEY for the env (reward.terms.action.params.mean_action).
    """

    def __init__(
        self,
        offset: torch.Tensor,
        scale: float,
        action_key: str = "action",
        action_map: str = "affine",
        map_mean: bool = False,
        margin: float = 0.01,
    ):
        super().__init__(in_keys=[], out_keys=[], in_keys_inv=[action_key], out_keys_inv=[action_key])
        if scale <= 0:
            raise ValueError(f"arch.action_scale must be > 0 (got {scale})")
        if action_map not in ACTION_MAPS:
            raise ValueError(f"arch.action_map must be one of {ACTION_MAPS} (got {action_map!r})")
        offset = torch.as_tensor(offset, dtype=torch.float32)
        if action_map == "asymmetric":
            if (offset.abs() > 1).any():
                raise ValueError("arch.action_map=asymmetric needs offsets within [-1, 1]")
            if not 0 <= margin < 1:
                raise ValueError(f"JointTargetAffine: margin must be in [0, 1) (got {margin})")
            offset = offset.clamp(-1.0 + margin, 1.0 - margin)
        self.register_buffer("offset", offset)
        self.scale = float(scale)
        self.action_map = action_map
        self.map_mean = bool(map_mean)

    def joint_targets(self, action: torch.Tensor) -> torch.Tensor:
        offset = self.offset.to(device=action.device, dtype=action.dtype)
        if self.action_map == "affine":
            return (offset + self.scale * action).clamp(-1.0, 1.0)
        a = action.clamp(-1.0, 1.0)
        span = torch.where(a > 0, 1.0 - offset, 1.0 + offset)
        return (offset + self.scale * a * span).clamp(-1.0, 1.0)

    def _inv_apply_transform(self, action: torch.Tensor) -> torch.Tensor:
        return self.joint_targets(action)

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        mean = tensordict.get("loc", None) if self.map_mean else None
        tensordict = super()._inv_call(tensordict)
        if mean is not None and mean.shape == tensordict.get(self.in_keys_inv[0]).shape:
            tensordict.set(MEAN_ACTION_KEY, self.joint_targets(mean))
        return tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase):
        return tensordict_reset


# arch.action_joints: which of the walker's 56 actuators the policy drives (arch=simple). The
# others get a zero action, which JointTargetAffine maps to their offset (the stand pose with
# arch.action_offset=stand): held, not limp.
LEGS = tuple(
    f"{side}{joint}"
    for side in "lr"
    for joint in ("femurrx", "femurry", "femurrz", "tibiarx", "footrx", "footrz", "toesrx")
)
TRUNK = tuple(f"{part}{axis}" for part in ("lowerback", "upperback", "thorax") for axis in ("rx", "ry", "rz"))
ACTION_JOINTS = {"all": None, "legs_and_trunk": LEGS + TRUNK, "legs": LEGS}


class JointSubset(Transform):
    """The policy's action covers `driven` of the env's actuators (arch.action_joints); on its way
    into the env it is spread into the full action with zeros for the rest. A diagnostic of
    how the policy's action dimension limits learning (PPO's likelihood-ratio gradient grows
    noisier with every dimension it explores in), and a lower-body controller. It goes after
    JointTargetAffine in the stack, so its inverse runs first: the affine map sees 56 dims."""

    def __init__(self, actuator_names: Sequence[str], driven: Sequence[str], action_key: str = "action"):
        super().__init__(in_keys=[], out_keys=[], in_keys_inv=[action_key], out_keys_inv=[action_key])
        names = list(actuator_names)
        unknown = [j for j in driven if j not in names]
        if unknown:
            raise ValueError(f"arch.action_joints: the walker has no actuators {unknown} (actuators: {names})")
        self.register_buffer("index", torch.tensor([names.index(j) for j in driven], dtype=torch.long))
        self.full_size = len(names)

    def transform_action_spec(self, action_spec):
        if isinstance(action_spec, Composite):
            action_spec = action_spec.clone()
            key = self.in_keys_inv[0]
            action_spec[key] = self.transform_action_spec(action_spec[key])
            return action_spec
        if action_spec.shape[-1] != self.full_size:
            raise ValueError(
                f"JointSubset: the env's action has {action_spec.shape[-1]} dims, the walker {self.full_size} actuators"
            )
        low = action_spec.space.low[..., self.index]
        high = action_spec.space.high[..., self.index]
        return Bounded(
            low=low,
            high=high,
            shape=(*action_spec.shape[:-1], len(self.index)),
            dtype=action_spec.dtype,
            device=action_spec.device,
        )

    def _inv_apply_transform(self, action: torch.Tensor) -> torch.Tensor:
        full = action.new_zeros((*action.shape[:-1], self.full_size))
        full[..., self.index.to(action.device)] = action
        return full

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase):
        return tensordict_reset
