"""Left-right mirror maps of the policy's observation and action (Yu et al. 2018's symmetry loss).

Nothing here is typed by hand: the maps are derived from the compiled model.
- The mirror plane: the humanoid's zero pose (qpos0) is left-right symmetric; its lateral axis is
  the mean direction from each right body to its left partner (l*/r* body names), and the
  reflection M0 = I - 2 n n^T. Every frame f (a body or a sensor site) sees it as
  R_f^T M0 R_f, a signed permutation for this model (checked).
- Joints (the 56 actions, joints_pos, joints_vel, actuator_activation): the partner of l<x> is
  r<x> (centre joints are their own partners); the sign is that of <axis_partner, -M0 axis>,
  since a reflection turns a rotation about a into one about -M0 a. The joint ranges must be
  mirrored too (checked), so normalized joint targets mirror with the same signs.
- Vectors in a frame (end effectors and appendages in the root frame, world z axis, velocimeter,
  accelerometer) map by the frame's reflection; pseudo-vectors (gyro, the upper-arm torques) by
  minus it; sensors and bodies named l*/r* swap. orientation (the root's world rotation matrix)
  maps to M_w R M_root, with the world mirrored across its x-z plane (y -> -y): the same plane
  the task's mirrored plan uses.
- Task entries: the clock moves by half a gait cycle ([sin, cos] -> -[sin, cos]: the right-swing
  half and the left-swing half swap); footsteps in the heading frame [x, y, z, yaw] -> [x, -y, z,
  -yaw].

A map is a `SignedPermutation`: mirror(x)[..., k] = sign[k] * x[..., index[k]].
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from footsteps.sim.model import HumanoidModel, build_humanoid_model

WORLD_MIRROR = np.diag([1.0, -1.0, 1.0])  # the world's x-z plane: y -> -y


@dataclass(frozen=True)
class SignedPermutation:
    """mirror(x)[..., k] = sign[k] * x[..., index[k]] + offset[k] (offset: normalized joint
    targets of joints whose range is not exactly mirrored in the model)."""

    index: np.ndarray  # [n] int
    sign: np.ndarray  # [n] (+-1, or a range ratio for normalized targets)
    offset: np.ndarray | None = None

    def __post_init__(self):
        if sorted(self.index.tolist()) != list(range(len(self.index))):
            raise ValueError("a mirror map must be a permutation of the entries")

    def __len__(self) -> int:
        return len(self.index)

    def _offset(self) -> np.ndarray:
        return np.zeros(len(self.index)) if self.offset is None else self.offset

    def __call__(self, x):
        if isinstance(x, torch.Tensor):
            index = torch.as_tensor(self.index, device=x.device)
            out = x[..., index] * torch.as_tensor(self.sign, dtype=x.dtype, device=x.device)
            if self.offset is not None:
                out = out + torch.as_tensor(self.offset, dtype=x.dtype, device=x.device)
            return out
        return np.asarray(x)[..., self.index] * self.sign + self._offset()

    @classmethod
    def concat(cls, parts: list[SignedPermutation]) -> SignedPermutation:
        offsets = np.cumsum([0] + [len(p) for p in parts])
        return cls(
            np.concatenate([p.index + o for p, o in zip(parts, offsets)]),
            np.concatenate([p.sign for p in parts]),
            np.concatenate([p._offset() for p in parts]),
        )

    @classmethod
    def identity(cls, n: int) -> SignedPermutation:
        return cls(np.arange(n), np.ones(n))


def _short(name: str) -> str:
    return name.split("/")[-1]


def lr_partner(names: list[str], prefix: str = "") -> list[int]:
    """Index of each name's mirror partner: <prefix>l<x> <-> <prefix>r<x>, else itself."""
    where = {n: i for i, n in enumerate(names)}
    partner = []
    for name in names:
        rest = name[len(prefix) :] if name.startswith(prefix) else None
        swapped = None
        if rest and rest[0] in "lr":
            swapped = prefix + {"l": "r", "r": "l"}[rest[0]] + rest[1:]
        partner.append(where[swapped] if swapped in where else where[name])
    return partner


def _as_signed_permutation(q: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """3x3 q with v' = q v -> (index, sign) with v'[k] = sign[k] v[index[k]]."""
    index = np.abs(q).argmax(axis=1)
    sign = np.sign(q[np.arange(3), index])
    rebuilt = np.zeros((3, 3))
    rebuilt[np.arange(3), index] = sign
    if np.abs(q - rebuilt).max() > 0.02 or sorted(index.tolist()) != [0, 1, 2]:
        raise ValueError(f"mirror map of {what} is not a signed permutation:\n{np.round(q, 3)}")
    return index, sign


class MirrorMaps:
    """The mirror maps of one compiled humanoid: joints (actions), observation entries."""

    def __init__(self, hm: HumanoidModel):
        self.hm = hm
        model = hm.model
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        self._data = data
        bodies = [_short(model.body(b).name) for b in range(model.nbody)]
        self.body_partner = lr_partner(bodies)
        pairs = [(b, p) for b, p in enumerate(self.body_partner) if bodies[b].startswith("l") and p != b]
        lateral = np.mean([data.xpos[b] - data.xpos[p] for b, p in pairs], axis=0)
        lateral /= np.linalg.norm(lateral)
        self.reflection = np.eye(3) - 2.0 * np.outer(lateral, lateral)  # M0, world, zero pose
        self.joints = self._joint_map()

    # -- frames -----------------------------------------------------------------------------

    def reflection_in(self, kind: str, i: int) -> np.ndarray:
        """The mirror reflection as seen in frame i ("body" or "site"): R_i^T M0 R_i."""
        return self._frame(kind, i).T @ self.reflection @ self._frame(kind, i)

    def _frame(self, kind: str, i: int) -> np.ndarray:
        d = self._data
        return (d.xmat[i] if kind == "body" else d.site_xmat[i]).reshape(3, 3)

    def _vector_map(self, frames: list[tuple[str, int, int]], pseudo: bool, what: str) -> SignedPermutation:
        """Vectors [3 per frame] in frames i, mirrored into their partners p: R_p^T M0 R_i."""
        index = []
        for slot, (kind, i, p) in enumerate(frames):
            q = self._frame(kind, p).T @ self.reflection @ self._frame(kind, i)
            idx, sgn = _as_signed_permutation(-q if pseudo else q, what)
            # mirrored[partner slot][k] = sgn[k] * value[slot][idx[k]]
            index.append((slot, idx, sgn))
        slot_of = {(kind, i): s for s, (kind, i, _) in enumerate(frames)}
        out_index, out_sign = np.zeros(3 * len(frames), dtype=int), np.zeros(3 * len(frames))
        for slot, idx, sgn in index:
            kind, i, p = frames[slot]
            dst = slot_of[(kind, p)]
            out_index[3 * dst : 3 * dst + 3] = 3 * slot + idx
            out_sign[3 * dst : 3 * dst + 3] = sgn
        return SignedPermutation(out_index, out_sign)

    # -- joints -----------------------------------------------------------------------------

    def _joint_map(self) -> SignedPermutation:
        model, hm, d = self.hm.model, self.hm, self._data
        joint_ids = [int(np.flatnonzero(model.jnt_qposadr == adr)[0]) for adr in hm.joint_qpos_adr]
        names = [_short(model.joint(j).name) for j in joint_ids]
        partner = lr_partner(names)
        sign = np.zeros(len(names))
        for k, p in enumerate(partner):
            a, b = d.xaxis[joint_ids[k]], d.xaxis[joint_ids[p]]
            s = float(np.dot(b, -self.reflection @ a))
            if abs(abs(s) - 1.0) > 0.02:
                raise ValueError(f"joint {names[k]} and its mirror {names[p]} have unmirrored axes ({s:.3f})")
            sign[p] = np.sign(s)
        # mirrored[p] = sign[p] * q[k] for k -> p: index[p] = k
        out = np.zeros(len(names), dtype=int)
        for k, p in enumerate(partner):
            out[p] = k
        self.joint_names = names
        return SignedPermutation(out, sign)

    def _target_map(self) -> SignedPermutation:
        """Normalized targets a = (2q - (hi + lo)) / (hi - lo): mirrored through the joint angle,
        q_p = s q_k. Where the model's ranges are mirrored (most joints) this is a signed
        permutation; where not (humerusrz in this model) it is affine, still an involution."""
        lo, hi = self.hm.joint_range.T
        k = self.joints.index
        s = self.joints.sign
        # a_p = (2 s q_k - (hi_p + lo_p)) / (hi_p - lo_p), q_k = lo_k + (a_k + 1)(hi_k - lo_k) / 2
        scale = s * (hi[k] - lo[k]) / (hi - lo)
        offset = (2 * s * lo[k] + s * (hi[k] - lo[k]) - (hi + lo)) / (hi - lo)
        return SignedPermutation(k, scale, offset)

    # -- observations -----------------------------------------------------------------------

    def observable(self, key: str) -> SignedPermutation:
        """The map of one observation entry (its handler in OBSERVABLE_MAPS)."""
        if key not in OBSERVABLE_MAPS:
            raise KeyError(f"no mirror map for observation entry {key!r}")
        return OBSERVABLE_MAPS[key](self, key)

    def _root_axes(self, what: str) -> tuple[np.ndarray, np.ndarray]:
        """The reflection in the root frame, as (index, sign)."""
        return _as_signed_permutation(self.reflection_in("body", self.hm.root_body), what)

    def _bodies_in_root_frame(self, bodies: list[int], what: str) -> SignedPermutation:
        """Body positions [3 per body] in the root frame: partners swap, axes as the root's reflection says."""
        # Vectors expressed in the root frame, so every slot uses the root's reflection.
        root_ip, root_sg = self._root_axes(what)
        index, sign = [], []
        where = {b: s for s, b in enumerate(bodies)}
        for b in bodies:
            src = where[self.body_partner[b]]
            index += list(3 * src + root_ip)
            sign += list(root_sg)
        return SignedPermutation(np.array(index), np.array(sign))

    def _orientation(self, what: str) -> SignedPermutation:
        """The root's world rotation matrix R (row-major) -> M_w R M_root."""
        # Entry (i, j) -> M_w[i] * M_root[j] with axes permuted.
        r_index, r_sign = self._root_axes(what)
        w_index, w_sign = _as_signed_permutation(WORLD_MIRROR, what)
        index = np.array([3 * w_index[i] + r_index[j] for i in range(3) for j in range(3)])
        sign = np.array([w_sign[i] * r_sign[j] for i in range(3) for j in range(3)])
        return SignedPermutation(index, sign)

    def _sensor_site(self, adr: int) -> int:
        """The site of the sensor whose data holds address `adr`."""
        model = self.hm.model
        return int(model.sensor_objid[np.searchsorted(model.sensor_adr, adr, side="right") - 1])

    def _site_partners(self) -> list[int]:
        model = self.hm.model
        return lr_partner([_short(model.site(s).name) for s in range(model.nsite)])

    def _site_vectors(self, first_adrs, pseudo: bool, what: str) -> SignedPermutation:
        """3-vector sensors (the first data address of each), mirrored into their partner sites."""
        partner = self._site_partners()
        sites = [self._sensor_site(a) for a in first_adrs]
        return self._vector_map([("site", s, partner[s]) for s in sites], pseudo, what)

    def _touch_sensors(self) -> SignedPermutation:
        """Scalar touch sensors: each swaps with its partner site's."""
        partner = self._site_partners()
        sites = [self._sensor_site(a) for a in self.hm.touch_adr]
        where = {s: k for k, s in enumerate(sites)}
        index = np.array([where[partner[s]] for s in sites])
        return SignedPermutation(index, np.ones(len(sites)))

    def observation(self, keys: list[str]) -> SignedPermutation:
        """The map of the policy's concatenated observation (env.observation_keys order)."""
        return SignedPermutation.concat([self.observable(k) for k in keys])

    @property
    def action(self) -> SignedPermutation:
        """The 56 normalized joint targets."""
        return self._target_map()


# The map of each observation entry, as handler(maps, key) (key: the name errors report).
# Adding an observable is one entry here.
OBSERVABLE_MAPS: dict[str, Callable[[MirrorMaps, str], SignedPermutation]] = {
    "joints_pos": lambda maps, key: maps.joints,
    "joints_vel": lambda maps, key: maps.joints,
    "actuator_activation": lambda maps, key: maps.action,
    "body_height": lambda maps, key: SignedPermutation.identity(1),
    "end_effectors_pos": lambda maps, key: maps._bodies_in_root_frame(list(maps.hm.end_effector_bodies), key),
    "appendages_pos": lambda maps, key: maps._bodies_in_root_frame(
        [*maps.hm.end_effector_bodies, maps.hm.head_body], key
    ),
    "world_zaxis": lambda maps, key: maps._vector_map([("body", maps.hm.root_body, maps.hm.root_body)], False, key),
    "orientation": lambda maps, key: maps._orientation(key),
    # One 3-vector sensor each; angular velocity is a pseudo-vector.
    "sensors_gyro": lambda maps, key: maps._site_vectors(maps.hm.gyro_adr[:1], True, key),
    "sensors_velocimeter": lambda maps, key: maps._site_vectors(maps.hm.velocimeter_adr[:1], False, key),
    "sensors_accelerometer": lambda maps, key: maps._site_vectors(maps.hm.accelerometer_adr[:1], False, key),
    # The upper-arm torque sensors: 3 addresses each, pseudo-vectors.
    "sensors_torque": lambda maps, key: maps._site_vectors(maps.hm.torque_adr[::3], True, key),
    "sensors_touch": lambda maps, key: maps._touch_sensors(),
    # Half a gait cycle: [sin, cos] -> -[sin, cos].
    "clock": lambda maps, key: SignedPermutation(np.arange(2), -np.ones(2)),
    # Two footsteps in the heading frame: [x, y, z, yaw] -> [x, -y, z, -yaw].
    "footsteps": lambda maps, key: SignedPermutation(np.arange(8), np.array([1.0, -1, 1, -1] * 2)),
}


class MirrorLoss:
    """Yu et al. 2018's symmetry loss, as LearningHumanoidWalking's PPO uses it (mirror_coeff):
    MSE between the policy's mean action on mirrored observations and the mirror of its mean
    action. With a decoder (arch=locomotion|general) the latent has no known mirror map, so the
    comparison is between *decoded joint targets* through the frozen decoder: decode(mirrored
    proprioception, mean latent on mirrored observations) against the mirror of decode(
    proprioception, mean latent). Gradients flow through both sides (to the policy only)."""

    def __init__(self, maps: MirrorMaps, observation_keys: list[str], policy_mean, decoder=None):
        self.observation = maps.observation(list(observation_keys))
        self.action = maps.action
        self.policy_mean = policy_mean  # observation -> mean action (latent for decoder archs)
        self.decoder = decoder  # a LowLevelDecoder transform, or None
        if decoder is not None:
            self.proprio = maps.observation(list(decoder.in_keys))

    def __call__(self, batch) -> torch.Tensor:
        obs = batch.get("observation")
        mean = self.policy_mean(obs)
        mirrored_mean = self.policy_mean(self.observation(obs))
        if self.decoder is None:
            return (mirrored_mean - self.action(mean)).square().mean()
        proprio = batch.get(self.decoder.proprio_key)
        targets = self._decode(proprio, mean)
        mirrored_targets = self._decode(self.proprio(proprio), mirrored_mean)
        return (mirrored_targets - self.action(targets)).square().mean()

    def _decode(self, proprio: torch.Tensor, latent: torch.Tensor) -> torch.Tensor:
        decoder = self.decoder.decoder  # frozen: no parameter gradients, but the latent's
        reference = decoder.obs_mean
        z = latent.clamp(-self.decoder.max_latent, self.decoder.max_latent)
        return decoder(proprio.to(reference), z.to(reference))


def make_mirror_loss(cfg, env, policy_mean) -> MirrorLoss | None:
    """The symmetry loss of algo.mirror_coef > 0 over `policy_mean`, else None (PPO and SAC).

    The mirror maps come from a walker-only model (build_humanoid_model(num_step_boxes=0)).

    Args:
        cfg: the run's Config; algo.mirror_coef (<= 0: no loss) and env.observation_keys (the
            order of the concatenated observation) are read.
        env: the TransformedEnv; a LowLevelDecoder among its transforms makes the loss compare
            decoded joint targets instead of actions.
        policy_mean: a callable observation [..., obs_dim] -> the policy's mean (deterministic)
            action [..., action_dim], differentiable in the policy's parameters (PPO:
            PPOModels.head.net; SAC: the tanh of the actor's loc, scaled to the action box); a
            latent for the decoder archs.

    Returns:
        A MirrorLoss, called on a batch with "observation" (raw or normalized, as policy_mean
        reads it; and "decoder_proprio" with a decoder) to give the scalar MSE between the mean
        on mirrored observations and the mirrored mean (of the decoded targets with a decoder);
        None when algo.mirror_coef <= 0. The weight mirror_coef is not applied here.

    Raises:
        KeyError: an env.observation_keys entry (or a decoder observation) has no mirror map.
    """
    if cfg.algo.mirror_coef <= 0:
        return None
    from footsteps.decoders import LowLevelDecoder

    transforms = getattr(env.transform, "transforms", [env.transform])
    decoder = next((t for t in transforms if isinstance(t, LowLevelDecoder)), None)
    # The maps come from the walker alone: a model of its own, without the task's boxes.
    maps = MirrorMaps(build_humanoid_model(num_step_boxes=0))
    return MirrorLoss(maps, cfg.env.observation_keys, policy_mean, decoder)
