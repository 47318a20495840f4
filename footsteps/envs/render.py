"""Offscreen frames of one simulation of the batch, with its target markers and stair boxes.

`FollowCamera` renders an MjData with mujoco.Renderer through a free camera that follows the
root (lookat = root position) at a fixed distance, elevation and azimuth, by default relative
to the walker's heading at spawn (azimuth 90: a side view). FootstepEnv.render() uses it, so
TorchRL's PixelRenderTransform and VideoRecorder record the env unchanged. Without a working
OpenGL backend (MUJOCO_GL=egl or osmesa) creating the renderer raises RenderUnavailable.
Every footstep of the plan is drawn as a flat disc on the ground (green once reached), so a video
shows the whole plan and not only the T1 and T2 markers of the model.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import mujoco
import numpy as np


class RenderUnavailable(RuntimeError):
    """No frame can be rendered here (no OpenGL backend)."""


@dataclass(frozen=True)
class RenderOptions:
    width: int = 480
    height: int = 360  # at most the model's offscreen buffer (640 x 480)
    distance: float = 3.5  # m from the root
    azimuth: float = 90.0  # degrees, relative to the walker's heading at spawn (90: side view)
    elevation: float = -15.0  # degrees
    relative_azimuth: bool = True  # False: azimuth in the world frame
    shadows: bool = False  # off: about 5x faster with software (llvmpipe) EGL
    reflections: bool = False


PLAN_RGBA = {True: (0.2, 0.75, 0.3, 0.55), False: (0.95, 0.95, 0.95, 0.55)}  # reached, ahead
PLAN_DISC = (0.07, 0.002)  # radius, half height [m]


def add_plan_markers(scene: mujoco.MjvScene, footsteps: np.ndarray, reached: int) -> None:
    """Add the plan's footsteps ([S, >= 3] x, y, z) to `scene` as discs; the first `reached` green."""
    for k, step in enumerate(np.asarray(footsteps, dtype=np.float64)):
        if scene.ngeom >= scene.maxgeom:
            return
        pos = np.array([step[0], step[1], step[2] + PLAN_DISC[1] + 0.001])
        mujoco.mjv_initGeom(
            scene.geoms[scene.ngeom],
            mujoco.mjtGeom.mjGEOM_CYLINDER,
            np.array([PLAN_DISC[0], PLAN_DISC[1], 0.0]),
            pos,
            np.eye(3).ravel(),
            np.array(PLAN_RGBA[k < reached], dtype=np.float32),
        )
        scene.ngeom += 1


def _even(n: int) -> int:
    # H.264 wants even sizes.
    return max(16, int(n) - int(n) % 2)


class FollowCamera:
    """A mujoco.Renderer of one size and a free camera placed per frame."""

    def __init__(self, model: mujoco.MjModel, options: RenderOptions):
        backend = os.environ.get("MUJOCO_GL", "")
        if backend.lower() in ("disable", "disabled", "off", "false", "0"):
            raise RenderUnavailable(
                "rendering is disabled (MUJOCO_GL=disable: no EGL or OSMesa library was found); "
                "install one and set MUJOCO_GL=egl or osmesa"
            )
        self.width, self.height = _even(options.width), _even(options.height)
        max_w, max_h = model.vis.global_.offwidth, model.vis.global_.offheight
        if self.width > max_w or self.height > max_h:
            raise ValueError(
                f"render size {self.width}x{self.height} exceeds the model's offscreen buffer "
                f"{max_w}x{max_h}; lower the width / height"
            )
        try:
            self.renderer = mujoco.Renderer(model, self.height, self.width)
        except Exception as err:  # the GL context cannot be made: no display, no EGL/OSMesa
            raise RenderUnavailable(
                f"no working OpenGL backend (MUJOCO_GL={backend or 'unset'}): "
                f"{type(err).__name__}: {err}. Set MUJOCO_GL=egl or osmesa"
            ) from err
        self.options = options
        scene = self.renderer.scene
        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(options.shadows)
        scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = bool(options.reflections)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance = float(options.distance)
        self.camera.elevation = float(options.elevation)

    def frame(
        self,
        data: mujoco.MjData,
        lookat: np.ndarray,
        spawn_heading: float,
        plan: np.ndarray | None = None,
        reached: int = 0,
    ) -> np.ndarray:
        """[H, W, 3] uint8 RGB of `data` seen from the follow camera, with `plan`'s footsteps."""
        azimuth = float(self.options.azimuth)
        if self.options.relative_azimuth:
            azimuth += math.degrees(spawn_heading)
        self.camera.azimuth = azimuth
        self.camera.lookat[:] = lookat
        self.renderer.update_scene(data, camera=self.camera)
        if plan is not None:
            add_plan_markers(self.renderer.scene, plan, reached)
        return self.renderer.render().copy()

    def close(self) -> None:
        renderer, self.renderer = getattr(self, "renderer", None), None
        if renderer is not None:
            renderer.close()
