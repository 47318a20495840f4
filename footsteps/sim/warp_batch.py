"""The same batch of simulations as footsteps.sim.batch.PhysicsBatch, stepped by MuJoCo Warp.

All envs are the worlds of one `mujoco_warp` Data built from the same compiled MjModel, so one
kernel launch steps every world. The control step follows PhysicsBatch's (dm_control's Euler
convention): the acceleration stage of the current state with the new ctrl, `control_substeps`
Euler steps, then a forward pass so that positions, velocities, sensors (the acceleration-stage
ones too) and contacts describe the new state. mjw.step runs forward + Euler, so a control step
is `control_substeps` mjw.step calls and one mjw.forward; on a CUDA device they are captured
once as a CUDA graph and replayed.

Stairs boxes and target markers are mocap bodies, whose poses live per world in Data.mocap_pos /
mocap_quat, so every world has its own. The env reads the warp arrays through `tensors`, torch
views made by wp.to_torch (no copies), and through `arrays`, the numpy snapshot its task code
reads (on the CPU device, one float64 copy per control step; on CUDA, the copy to the host).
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
            "MuJoCo Warp: %d worlds on %s; its first run compiles the kernels (minutes on 2 cores), "
            "cached in %s", num_envs, device, wp.config.kernel_cache_dir,
        )
        self.hm = hm
        self.device = warp_device(wp, device)
        self.torch_device = torch.device("cpu" if self.device.is_cpu else f"cuda:{self.device.ordinal}")
        with wp.ScopedDevice(self.device):
            try:
                self.model = mjw.put_model(hm.model)
            except NotImplementedError as err:
                raise ValueError(
                    f"MuJoCo Warp does not support this model: {err} Use env.backend=mujoco, "
                    "or remove that feature from the model."
                ) from err
            self.model.opt.warn_overflow = 0  # overflows are checked and logged here instead
            self.data = mjw.make_data(
                hm.model, nworld=num_envs, nconmax=contacts_per_world, njmax=constraints_per_world
            )
        self._num_envs = num_envs
        self._constraints_per_world = constraints_per_world
        self.tensors = self._views()
        self.arrays = SimArrays.empty(hm, num_envs)
        self.contacts = ContactSummary(num_envs)
        self.diverged = np.zeros(num_envs, dtype=bool)
        dev = self.torch_device
        foot = torch.as_tensor(hm.foot_geom_side >= 0)
        walker, ground = torch.as_tensor(hm.walker_geom), torch.as_tensor(hm.ground_geom)
        self._self_pair = (walker[:, None] & walker[None, :]).to(dev)
        foot_ground = (foot[:, None] & ground[None, :]) | (ground[:, None] & foot[None, :])
        self._foot_ground_pair = foot_ground.to(dev)
        self._host = mujoco.MjData(hm.model)  # one world copied out (rendering, kinematics)
        self.datas = HostWorlds(self)
        self._graph = None
        self._overflow_logged = False

    def _views(self) -> dict[str, torch.Tensor]:
        """Torch views of the warp arrays the env reads and writes (wp.to_torch: no copies)."""
        d, n, to = self.data, self._num_envs, self._wp.to_torch
        c = d.contact
        return {
            "qpos": to(d.qpos), "qvel": to(d.qvel), "qacc": to(d.qacc), "act": to(d.act),
            "ctrl": to(d.ctrl), "sensordata": to(d.sensordata), "xpos": to(d.xpos),
            "xmat": to(d.xmat).reshape(n, -1, 9), "cvel": to(d.cvel),
            "subtree_com": to(d.subtree_com), "actuator_force": to(d.actuator_force),
            "mocap_pos": to(d.mocap_pos), "mocap_quat": to(d.mocap_quat),
            "nacon": to(d.nacon), "nefc": to(d.nefc), "contact_geom": to(c.geom),
            "contact_pos": to(c.pos), "contact_world": to(c.worldid),
        }

    @property
    def num_envs(self) -> int:
        return self._num_envs

    def close(self) -> None:
        self._graph = None

    # -- stepping ---------------------------------------------------------------------------

    def step(self, ctrl: np.ndarray) -> None:
        """Advance every world by one control step with joint targets `ctrl` [N, nu]."""
        self.tensors["ctrl"].copy_(torch.as_tensor(ctrl, dtype=torch.float32))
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
        for f in fields(SimArrays):
            # One copy to the host (float64), which the env's numpy task code reads.
            getattr(self.arrays, f.name)[:] = t[f.name].cpu().numpy()
        finite = torch.isfinite(t["qpos"]).all(1) & torch.isfinite(t["qvel"]).all(1)
        huge = (t["qacc"].abs() > MAX_VALUE).any(1) | (t["qvel"].abs() > MAX_VALUE).any(1)
        self.diverged[:] = (~finite | huge).cpu().numpy()
        self._summarize_contacts()

    def _summarize_contacts(self) -> None:
        t, n = self.tensors, self._num_envs
        count = int(t["nacon"][0])
        capacity = t["contact_world"].shape[0]
        if count > capacity and not self._overflow_logged:
            log.warning(
                "MuJoCo Warp found %d contacts, room for %d: the rest were dropped "
                "(raise contacts_per_world)", count, capacity,
            )
            self._overflow_logged = True
        count = min(count, capacity)
        if not self._overflow_logged and int(t["nefc"].max()) > self._constraints_per_world:
            log.warning(
                "a MuJoCo Warp world has %d constraint rows, room for %d: the rest were dropped "
                "(raise constraints_per_world)", int(t["nefc"].max()), self._constraints_per_world,
            )
            self._overflow_logged = True
        geom, world = t["contact_geom"][:count].long(), t["contact_world"][:count].long()
        z = t["contact_pos"][:count, 2]
        foot_ground = self._foot_ground_pair[geom[:, 0], geom[:, 1]]
        ground_z = torch.full((n,), torch.inf, device=z.device)
        ground_z.scatter_reduce_(0, world[foot_ground], z[foot_ground], reduce="amin")
        ground_z[torch.isinf(ground_z)] = torch.nan
        self_pair = self._self_pair[geom[:, 0], geom[:, 1]]
        self_collision = torch.zeros(n, dtype=torch.bool, device=z.device)
        self_collision[world[self_pair]] = True
        self.contacts.ground_z[:] = ground_z.cpu().numpy()
        self.contacts.self_collision[:] = self_collision.cpu().numpy()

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
            t["act"][rows] = f32("act")
            t["ctrl"][rows] = f32("act")
            t["mocap_pos"][rows] = f32("mocap_pos")
            t["mocap_quat"][rows] = f32("mocap_quat")
            # Every world: forward only recomputes the others' derived quantities, unchanged.
            mjw.forward(self.model, self.data)
        self._after_change()

    def set_mocap(self, ids: np.ndarray, mocap_ids: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> None:
        """Move mocap bodies `mocap_ids` of worlds `ids`: pos [len(ids), k, 3], quat [.., k, 4]."""
        dev = self.torch_device
        rows = torch.as_tensor(ids, dtype=torch.long, device=dev)[:, None]
        cols = torch.as_tensor(mocap_ids, dtype=torch.long, device=dev)[None, :]
        self.tensors["mocap_pos"][rows, cols] = torch.as_tensor(pos, dtype=torch.float32, device=dev)
        self.tensors["mocap_quat"][rows, cols] = torch.as_tensor(quat, dtype=torch.float32, device=dev)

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
