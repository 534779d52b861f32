"""MuJoCo's OpenGL backend, chosen before MuJoCo is imported: EGL with Mesa's surfaceless platform where
no display exists (headless machines, CI), so rendering needs no X server and no GPU."""

from __future__ import annotations

import gc
import os
import sys
from functools import cache
from typing import Any

from tpil.errors import TpilError

INSTALL = "install tpil[metaworld] (pip install 'tpil[metaworld]')"


def choose_backend() -> str:
    """Set ``MUJOCO_GL`` (and EGL's platform) unless the user did; returns the backend MuJoCo will use.
    Without a display: ``egl`` on the ``surfaceless`` platform; with one: MuJoCo's default (GLFW)."""
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "egl"
        os.environ.setdefault("EGL_PLATFORM", "surfaceless")
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    return os.environ.get("MUJOCO_GL", "glfw")


def _no_backend(backend: str, e: BaseException) -> TpilError:
    why = str(e).strip().splitlines()[0][:160] if str(e).strip() else type(e).__name__
    return TpilError(
        f"MUJOCO_GL={backend}: no working OpenGL backend for MuJoCo ({why}); install Mesa's EGL "
        "(apt-get install libegl1 libgl1-mesa-dri) or set MUJOCO_GL to glfw (with a display) or osmesa"
    )


def import_mujoco() -> Any:
    """MuJoCo, imported after :func:`choose_backend` (it loads its OpenGL backend on import: a backend
    whose libraries are missing fails there)."""
    backend = choose_backend()
    try:
        import mujoco
    except ModuleNotFoundError as e:
        if e.name == "mujoco":
            raise TpilError(f"Meta-World is not installed: {INSTALL}") from None
        raise _no_backend(backend, e) from None
    except Exception as e:  # ImportError, RuntimeError or OSError from the backend's bindings
        raise _no_backend(backend, e) from None
    return mujoco


@cache
def check_rendering() -> None:
    """Render one frame of an empty model; a failure is one line naming the backend and what to install."""
    backend = choose_backend()
    mujoco = import_mujoco()
    failure: TpilError | None = None
    hook = sys.unraisablehook
    try:
        model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
        renderer = mujoco.Renderer(model, 16, 16)
        renderer.update_scene(mujoco.MjData(model))
        renderer.render()
        renderer.close()
    except Exception as e:  # each backend raises its own errors (ctypes, PyOpenGL, mujoco.FatalError)
        failure = _no_backend(backend, e)
        # the half-built renderer and context die with ``e``, quietly: their finalisers print an error each
        sys.unraisablehook = lambda *_: None
    if failure is not None:
        try:
            gc.collect()
        finally:
            sys.unraisablehook = hook
        raise failure
