"""The same batch of simulations as footsteps.sim.batch.PhysicsBatch, stepped by MuJoCo Warp.

All envs are the worlds of one `mujoco_warp` Data built from the same compiled MjModel, so one
kernel launch steps every world. The control step follows PhysicsBatch's (dm_control's Euler
convention): the acceleration stage of the current state with the new ctrl, `control_substeps`
Euler steps, then a forward pass so that positions, velocities, sensors (the acceleration-stage
ones too) and contacts describe the new state. mjw.step runs forward + Euler, so a control step
is `control_substeps` mjw.step calls and one mjw.forward; on a CUDA device they are captured
once as a CUDA graph and replayed.

Stairs boxes and target markers are mocap bodies, whose poses live per world in Data.mocap_pos /
mocap_quat, so every world has its own. The env reads the warp arrays through `tensors` (and
`sim`, the same as SimArrays), torch views made by wp.to_torch (no copies), and its task code
runs in torch on the same device; the contact summary and the divergence flags are tensors there
too. Nothing is copied to the host per step, except on the CPU device the capacity check of the
contact and constraint buffers (a few ints; on CUDA it runs every OVERFLOW_CHECK_EVERY steps).
`arrays` is a float64 numpy snapshot made on access, for tests and analysis.
MuJoCo Warp is float32: states agree with the CPU backend (float64) to float32 accuracy only.
"""

from __future__ import annotations

import logging
from dataclasses import fields

import mujoco
import numpy as np
import torch

from footsteps.sim.batch import ContactSummary, InitialState
from footsteps.sim.model import HumanoidModel
from footsteps.sim.observations import SimArrays

log = logging.getLogger(__name__)

WARP_INSTALL = "pip install -e '.[warp]'"  # the `warp` extra of pyproject.toml
MAX_VALUE = 1e10  # MuJoCo's mjMAXVAL: a larger qacc/qvel counts as diverged (mjWARN_BADQACC)
OVERFLOW_CHECK_EVERY = 100  # control steps between buffer-capacity checks on CUDA (a host read)


def import_warp():
    """warp and mujoco_warp, or an error that says how to install them."""
    try:
        import warp as wp

        wp.config.log_level = wp.LOG_WARNING  # no banner, no per-module compile lines
        import mujoco_warp as mjw
    except ImportError as err:
        raise RuntimeError(
            f"env.backend=warp needs MuJoCo Warp, which is not installed ({err}); install the "
            f"warp extra: {WARP_INSTALL}"
        ) from err
    return wp, mjw


def warp_device(wp, device: str | torch.device):
    """The warp device for the env's torch device, or an error naming the fix."""
    name = str(device)
    if name.startswith("cuda") and not wp.is_cuda_available():
        raise RuntimeError(
            f"device={name} but warp finds no CUDA GPU (driver missing or none present); run "
            f"with device=cpu, or on a GPU machine with a CUDA build of torch and {WARP_INSTALL}"
        )
    if name == "cuda":
        name = "cuda:0"
    return wp.get_device(name)


class WarpPhysicsBatch:
    """`num_envs` simulations of `hm.model` as the worlds of one mujoco_warp Data."""

    def __init__(
        self,
        hm: HumanoidModel,
        num_envs: int,
        device: str | torch.device = "cpu",
        contacts_per_world: int = 64,
        constraints_per_world: int = 512,
    ):
        wp, mjw = import_warp()
        self._wp, self._mjw = wp, mjw
        wp.init()
        log.info(
            "MuJoCo Warp: %d worlds on %s; its first run compiles the kernels (minutes on 2 cores), cached in %s",
            num_envs,
            device,
            wp.config.kernel_cache_dir,
        )
        self.hm = hm
        self.device = warp_device(wp, device)
        self.torch_device = torch.device("cpu" if self.device.is_cpu else f"cuda:{self.device.ordinal}")
        self.model, self.data = self._put_on_device(num_envs, contacts_per_world, constraints_per_world)
        self._num_envs = num_envs
        self._constraints_per_world = constraints_per_world
        self.tensors = self._views()
        self._root_force_set = False  # set_root_force wrote a force that is still applied
        self.sim = SimArrays(**{f.name: self.tensors[f.name] for f in fields(SimArrays)})
        self._init_contact_state(num_envs)
        self._steps = 0
        self._host = mujoco.MjData(hm.model)  # one world copied out (rendering, kinematics)
        self.datas = HostWorlds(self)
        self._graph = None
        self._overflow_logged = False
        self._mocap_cols: dict[tuple, torch.Tensor] = {}

    def _put_on_device(self, num_envs: int, contacts_per_world: int, constraints_per_world: int):
        """The mujoco_warp Model of `hm.model` and a Data of `num_envs` worlds, on this device."""
        mjw, hm = self._mjw, self.hm
        with self._wp.ScopedDevice(self.device):
            try:
                model = mjw.put_model(hm.model)
            except NotImplementedError as err:
                raise ValueError(
                    f"MuJoCo Warp does not support this model: {err} Use env.backend=mujoco, "
                    "or remove that feature from the model."
                ) from err
            model.opt.warn_overflow = 0  # overflows are checked and logged here instead
            data = mjw.make_data(hm.model, nworld=num_envs, nconmax=contacts_per_world, njmax=constraints_per_world)
        return model, data

    def _init_contact_state(self, num_envs: int) -> None:
        """The contact summary and divergence flags (tensors on this device), and the geom-pair
        masks that classify contacts: walker-walker (self collision) and foot-ground."""
        dev = self.torch_device
        self.contacts = ContactSummary(num_envs)
        self.contacts.ground_z = torch.full((num_envs,), torch.nan, device=dev)
        self.contacts.self_collision = torch.zeros(num_envs, dtype=torch.bool, device=dev)
        self.diverged = torch.zeros(num_envs, dtype=torch.bool, device=dev)
        hm = self.hm
        foot = torch.as_tensor(hm.foot_geom_side >= 0)
        walker, ground = torch.as_tensor(hm.walker_geom), torch.as_tensor(hm.ground_geom)
        self._self_pair = (walker[:, None] & walker[None, :]).to(dev)
        foot_ground = (foot[:, None] & ground[None, :]) | (ground[:, None] & foot[None, :])
        self._foot_ground_pair = foot_ground.to(dev)

    def _views(self) -> dict[str, torch.Tensor]:
        """Torch views of the warp arrays the env reads and writes (wp.to_torch: no copies)."""
        d, n, to = self.data, self._num_envs, self._wp.to_torch
        c = d.contact
        return {
            "qpos": to(d.qpos),
            "qvel": to(d.qvel),
            "qacc": to(d.qacc),
            "act": to(d.act),
            "ctrl": to(d.ctrl),
            "sensordata": to(d.sensordata),
            "xpos": to(d.xpos),
            "xmat": to(d.xmat).reshape(n, -1, 9),
            "cvel": to(d.cvel),
            "subtree_com": to(d.subtree_com),
            "actuator_force": to(d.actuator_force),
            "mocap_pos": to(d.mocap_pos),
            "mocap_quat": to(d.mocap_quat),
            "xfrc_applied": to(d.xfrc_applied),
            "nacon": to(d.nacon),
            "nefc": to(d.nefc),
            "contact_geom": to(c.geom),
            "contact_pos": to(c.pos),
            "contact_world": to(c.worldid),
        }

    @property
    def num_envs(self) -> int:
        return self._num_envs

    def close(self) -> None:
        self._graph = None

    # -- stepping ---------------------------------------------------------------------------

    @property
    def arrays(self) -> SimArrays:
        """A float64 numpy copy of the state the env reads (made on each access)."""
        return SimArrays(**{k: v.detach().cpu().double().numpy() for k, v in vars(self.sim).items()})

    def set_root_force(self, force) -> None:
        """Apply the world-frame force `force` [N, 3] (a tensor on this device) at the root
        body's centre of mass over the next control steps (xfrc_applied), or none (None)."""
        applied = self.tensors["xfrc_applied"][:, self.hm.root_body, :3]
        if force is None:
            if self._root_force_set:  # a write per step only while an assist is on
                applied.zero_()
                self._root_force_set = False
        else:
            self._root_force_set = True
            applied.copy_(torch.as_tensor(force, dtype=torch.float32, device=self.torch_device))

    def step(self, ctrl) -> None:
        """Advance every world by one control step with joint targets `ctrl` [N, nu] (a tensor
        on this device, or numpy)."""
        self.tensors["ctrl"].copy_(torch.as_tensor(ctrl, dtype=torch.float32, device=self.torch_device))
        wp = self._wp
        with wp.ScopedDevice(self.device):
            if not self.device.is_cuda:
                self._control_step()
            else:
                if self._graph is None:
                    self._control_step()  # loads the kernels, which a capture cannot
                    with wp.ScopedCapture() as capture:
                        self._control_step()
                    self._graph = capture.graph
                else:
                    wp.capture_launch(self._graph)
        self._after_change()

    def _control_step(self) -> None:
        mjw = self._mjw
        for _ in range(self.hm.control_substeps):
            mjw.step(self.model, self.data)
        mjw.forward(self.model, self.data)

    def physics_only(self, control_steps: int) -> None:
        """`control_steps` control steps of physics alone, ctrl unchanged (benchmarks)."""
        with self._wp.ScopedDevice(self.device):
            for _ in range(control_steps):
                if self._graph is not None:
                    self._wp.capture_launch(self._graph)
                else:
                    self._control_step()
            self._wp.synchronize_device(self.device)

    def _after_change(self) -> None:
        t = self.tensors
        finite = torch.isfinite(t["qpos"]).all(1) & torch.isfinite(t["qvel"]).all(1)
        huge = (t["qacc"].abs() > MAX_VALUE).any(1) | (t["qvel"].abs() > MAX_VALUE).any(1)
        self.diverged = ~finite | huge
        self._summarize_contacts()
        if self.device.is_cpu or self._steps % OVERFLOW_CHECK_EVERY == 0:
            self._check_overflow()
        self._steps += 1

    def _summarize_contacts(self) -> None:
        """Per world: the lowest foot-ground contact z (nan: none) and whether any walker geoms
        touch each other. All contact rows are read, those past the count masked, so the number
        of contacts need not come to the host."""
        t, n = self.tensors, self._num_envs
        capacity = t["contact_world"].shape[0]
        valid = torch.arange(capacity, device=self.torch_device) < t["nacon"][0]
        geom = t["contact_geom"].long()
        world = t["contact_world"].long().clamp(0, n - 1)
        foot_ground = self._foot_ground_pair[geom[:, 0], geom[:, 1]] & valid
        z = torch.where(foot_ground, t["contact_pos"][:, 2], torch.inf)
        ground_z = torch.full((n,), torch.inf, device=z.device)
        ground_z.scatter_reduce_(0, world, z, reduce="amin")
        self.contacts.ground_z = torch.where(torch.isinf(ground_z), torch.nan, ground_z)
        self_pair = (self._self_pair[geom[:, 0], geom[:, 1]] & valid).int()
        hits = torch.zeros(n, dtype=torch.int32, device=z.device).index_add_(0, world, self_pair)
        self.contacts.self_collision = hits > 0

    def _check_overflow(self) -> None:
        """Warn once when a contact or constraint buffer was too small (a host read)."""
        if self._overflow_logged:
            return
        t = self.tensors
        count, capacity = int(t["nacon"][0]), t["contact_world"].shape[0]
        if count > capacity:
            log.warning(
                "MuJoCo Warp found %d contacts, room for %d: the rest were dropped (raise contacts_per_world)",
                count,
                capacity,
            )
            self._overflow_logged = True
        elif int(t["nefc"].max()) > self._constraints_per_world:
            log.warning(
                "a MuJoCo Warp world has %d constraint rows, room for %d: the rest were dropped "
                "(raise constraints_per_world)",
                int(t["nefc"].max()),
                self._constraints_per_world,
            )
            self._overflow_logged = True

    # -- resets -----------------------------------------------------------------------------

    def reset_envs(self, ids: np.ndarray, states: list[InitialState]) -> None:
        """Restore worlds `ids` to new initial states; the others keep their state."""
        if len(ids) == 0:
            return
        wp, mjw, t = self._wp, self._mjw, self.tensors
        dev = self.torch_device
        mask = torch.zeros(self._num_envs, dtype=torch.bool, device=dev)
        rows = torch.as_tensor(ids, dtype=torch.long, device=dev)
        mask[rows] = True
        f32 = lambda key: torch.as_tensor(  # noqa: E731
            np.stack([getattr(s, key) for s in states]), dtype=torch.float32, device=dev
        )
        with wp.ScopedDevice(self.device):
            mjw.reset_data(self.model, self.data, reset=wp.from_torch(mask))
            t["qpos"][rows] = f32("qpos")
            if any(s.qvel is not None for s in states):
                t["qvel"][rows] = torch.as_tensor(
                    np.stack([np.zeros(self.hm.model.nv) if s.qvel is None else s.qvel for s in states]),
                    dtype=torch.float32,
                    device=dev,
                )
            t["act"][rows] = f32("act")
            t["ctrl"][rows] = f32("act")
            t["mocap_pos"][rows] = f32("mocap_pos")
            t["mocap_quat"][rows] = f32("mocap_quat")
            # Every world: forward only recomputes the others' derived quantities, unchanged.
            mjw.forward(self.model, self.data)
        self._after_change()

    def set_mocap(self, rows, mocap_ids: np.ndarray, pos, quat) -> None:
        """Move mocap bodies `mocap_ids` of the worlds where the bool mask `rows` [N] holds, to
        pos [N, k, 3], quat [N, k, 4]: one masked write on the device, no host round trip."""
        if rows.dtype not in (bool, np.bool_, torch.bool):
            raise TypeError(f"set_mocap takes a bool mask over the envs, got {rows.dtype} rows")
        dev, t = self.torch_device, self.tensors
        rows = torch.as_tensor(rows, device=dev)[:, None, None]
        key = tuple(np.asarray(mocap_ids).tolist())
        if key not in self._mocap_cols:  # made once: no host-to-device copy per step
            self._mocap_cols[key] = torch.as_tensor(key, dtype=torch.long, device=dev)
        cols = self._mocap_cols[key]
        for key, value in (("mocap_pos", pos), ("mocap_quat", quat)):
            value = torch.as_tensor(value, dtype=torch.float32, device=dev)
            t[key][:, cols] = torch.where(rows, value, t[key][:, cols])

    def host_data(self, i: int) -> mujoco.MjData:
        """World `i` copied into an MjData (for rendering; writes to it do not flow back)."""
        self._mjw.get_data_into(self._host, self.hm.model, self.data, world_id=int(i))
        return self._host


class HostWorlds:
    """`datas[i]` of PhysicsBatch for readers (render, video): world i copied into one MjData.

    Each access overwrites the same MjData; writing to it changes nothing in the simulation
    (set_mocap and reset_envs do).
    """

    def __init__(self, batch: WarpPhysicsBatch):
        self._batch = batch

    def __len__(self) -> int:
        return self._batch.num_envs

    def __getitem__(self, i: int) -> mujoco.MjData:
        if not -len(self) <= i < len(self):
            raise IndexError(f"world {i} out of range for {len(self)} worlds")
        return self._batch.host_data(i % len(self))
