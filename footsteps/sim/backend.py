"""Which physics steps the env's batch: MuJoCo on CPU threads, or MuJoCo Warp on `device`."""

from __future__ import annotations

import torch

from footsteps.sim.model import HumanoidModel


def make_physics_batch(hm: HumanoidModel, cfg, device: str | torch.device):
    """PhysicsBatch (env.backend=mujoco) or WarpPhysicsBatch (env.backend=warp) for EnvConfig `cfg`.

    The warp batch runs on the env's device; warp is imported only when it is chosen.

    Args:
        hm: the compiled model (footsteps.sim.model.build_humanoid_model).
        cfg: the EnvConfig: backend (mujoco | warp; any value but warp is mujoco), num_envs,
            num_threads (mujoco: 0 is os.cpu_count(), capped at num_envs), foot_force and
            termination.self_collision_min_tree_distance are read.
        device: the env's torch device; the warp batch's arrays live there, the mujoco batch
            always steps on the CPU.

    Returns:
        An object with the batch interface the env steps (`sim` arrays, `torch_device`, ...):
        WarpPhysicsBatch(hm, num_envs, device) for backend=warp, else PhysicsBatch(hm, num_envs,
        num_threads or None, self_collision_min_tree_distance, foot_forces=foot_force ==
        "contact") with one MjData per simulation.

    Raises:
        RuntimeError: a cuda `device` without a CUDA GPU (whatever the backend), or
            backend=warp without warp / mujoco_warp installed, or a cuda device warp cannot use.
        ValueError: backend=warp with foot_force=contact or with
            self_collision_min_tree_distance != 1.
    """
    if str(device).startswith("cuda") and not torch.cuda.is_available():
        from footsteps.sim.warp_batch import WARP_INSTALL

        raise RuntimeError(
            f"device={device} but torch {torch.__version__} finds no CUDA GPU: on a GPU machine "
            f"replace the pinned CPU build of torch by a CUDA build and install the warp extra "
            f"({WARP_INSTALL}), then use env.backend=warp; here, use device=cpu"
        )
    min_distance = cfg.termination.self_collision_min_tree_distance
    if cfg.backend == "warp":
        from footsteps.sim.warp_batch import WarpPhysicsBatch

        if getattr(cfg, "foot_force", "touch") != "touch":
            raise ValueError(
                "env.foot_force=contact is not supported with env.backend=warp yet (it sums "
                "mj_contactForce per contact on the host); use env.backend=mujoco or "
                "env.foot_force=touch"
            )
        if min_distance != 1:
            raise ValueError(
                "env.termination.self_collision_min_tree_distance other than 1 is not supported "
                "with env.backend=warp yet; use env.backend=mujoco or leave it at 1"
            )

        return WarpPhysicsBatch(hm, cfg.num_envs, device)
    from footsteps.sim.batch import PhysicsBatch

    return PhysicsBatch(
        hm,
        cfg.num_envs,
        cfg.num_threads or None,
        self_collision_min_tree_distance=min_distance,
        foot_forces=getattr(cfg, "foot_force", "touch") == "contact",
    )
