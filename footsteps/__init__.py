"""footsteps: hierarchical humanoid policies that walk on planned footsteps."""

import ctypes.util
import os


def _default_gl_backend() -> None:
    """Pick a headless OpenGL backend before dm_control or mujoco import one.

    Without MUJOCO_GL and without a display, dm_control tries GLFW first and warns that DISPLAY
    is missing. Prefer EGL, then OSMesa; with neither, rendering is disabled (video is skipped
    with a message, everything else works).
    """
    if os.environ.get("MUJOCO_GL") or os.environ.get("DISPLAY"):
        return
    for backend, library in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if ctypes.util.find_library(library):
            os.environ["MUJOCO_GL"] = backend
            if backend == "osmesa":
                os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
            return
    os.environ["MUJOCO_GL"] = "disable"


_default_gl_backend()


def quiet_library_warnings() -> None:
    """Filter torchrl 0.14's DeprecationWarnings about its own weight-updater classes, raised
    when it defines them at import (not about anything we call), so that every command does not
    open with four of them. Called again after importing dm_control: its composer module sets
    simplefilter("always", DeprecationWarning) at import, which puts them back."""
    import warnings

    warnings.filterwarnings(
        "ignore",
        message=r"Creating \w+WeightUpdater which inherits from WeightUpdaterBase",
        category=DeprecationWarning,
    )
    # wandb 0.31 imports a deprecated opentelemetry module; nothing a user can act on.
    warnings.filterwarnings(
        "ignore", message=r"The opentelemetry\._logs module is deprecated", category=DeprecationWarning
    )
    import logging

    # PyOpenGL logs "No OpenGL_accelerate module loaded" at INFO when rendering starts.
    logging.getLogger("OpenGL.acceleratesupport").setLevel(logging.WARNING)


quiet_library_warnings()
