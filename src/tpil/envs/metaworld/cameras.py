"""Meta-World's cameras, rendered fast: one MuJoCo renderer per camera, sized to the image and kept for the
env's life, with shadows, reflections, the skybox and multisampling off.

MuJoCo renders into an offscreen buffer of the size the model declares (640x480 for Meta-World) and
multisamples it; at 64x64 that is most of the cost. Here each renderer's buffer is the image's size.
At that size the cost is the triangles, not the pixels: the Sawyer arm's links, base and head hold 52k of
the scene's 68k mesh faces, and the wrist camera sees none of them. Each render first drops from MuJoCo's
scene every geom wholly outside the camera's view (:mod:`tpil.envs.metaworld.culling`): such a geom draws
no pixel (shadows and reflections are off), so the image is the same, sooner.

Rigs: ``train``, the model's five fixed cameras (``corner``, ``corner2``, ``corner3``, ``corner4``,
``topview``); ``random``, nine free cameras drawn for every trajectory around the table
(:class:`RandomRig`); or a comma-separated list of the model's camera names. The first-person camera is
the wrist camera ``gripperPOV`` in every rig.
"""

from __future__ import annotations

import atexit
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np

from tpil.envs.metaworld.culling import cull_outside_view

_LIVE: weakref.WeakSet[MetaWorldCameras] = weakref.WeakSet()


def _close_all() -> None:
    """Free every renderer while EGL is still up. Registered after MuJoCo is imported, so that it runs
    before MuJoCo's own exit handler terminates the EGL display (otherwise every renderer's finaliser
    prints an error at exit)."""
    for cams in list(_LIVE):
        cams.close()


FPV_CAMERA = "gripperPOV"
FIXED_RIG = ("corner", "corner2", "corner3", "corner4", "topview")
MOVING = ("behindGripper", "gripperPOV")  # attached to the arm: not third-person views


@dataclass(frozen=True)
class RandomRig:
    """``--rig random``: ``views`` free cameras per trajectory, camera ``k``'s azimuth uniform in the
    ``k``-th of ``views`` equal sectors of the full circle (so every side of the table is filmed), the
    rest uniform in their ranges; they look at the workspace centre moved by up to ``jitter`` metres."""

    views: int = 9
    elevation: tuple[float, float] = (-55.0, -20.0)  # degrees, below the horizon
    distance: tuple[float, float] = (1.1, 1.7)  # metres from the look-at point
    fovy: tuple[float, float] = (40.0, 60.0)  # degrees
    jitter: float = 0.08
    centre: tuple[float, float, float] = (0.0, 0.65, 0.05)  # the table's workspace

    def draw(self, rng: np.random.Generator) -> list[dict[str, Any]]:
        sector = 360.0 / self.views
        cams = []
        for k in range(self.views):
            look = np.asarray(self.centre) + rng.uniform(-self.jitter, self.jitter, 3) * np.array([1, 1, 0.5])
            cams.append({
                "azimuth": float(-180.0 + sector * (k + rng.uniform())),
                "elevation": float(rng.uniform(*self.elevation)),
                "distance": float(rng.uniform(*self.distance)),
                "fovy": float(rng.uniform(*self.fovy)),
                "lookat": [float(x) for x in look],
            })  # fmt: skip
        return cams


def _free_pose(spec: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, forward and up of a MuJoCo free camera (azimuth about z, elevation above the horizon)."""
    az, el = np.radians(spec["azimuth"]), np.radians(spec["elevation"])
    forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    up = np.array([-np.sin(el) * np.cos(az), -np.sin(el) * np.sin(az), np.cos(el)])
    return np.asarray(spec["lookat"]) - spec["distance"] * forward, forward, up


def _look_at(pos: np.ndarray, forward: np.ndarray, up: np.ndarray) -> list[float]:
    """The column-major OpenGL view matrix of a camera at ``pos`` looking along ``forward``."""
    f = forward / np.linalg.norm(forward)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ pos
    return [float(x) for x in m.T.reshape(-1)]


def _perspective(fovy: float, near: float, far: float) -> list[float]:
    f = 1.0 / np.tan(np.radians(fovy) / 2)
    m = np.zeros((4, 4))
    m[0, 0] = m[1, 1] = f
    m[2, 2], m[2, 3], m[3, 2] = (far + near) / (near - far), 2 * far * near / (near - far), -1.0
    return [float(x) for x in m.T.reshape(-1)]


class MetaWorldCameras:
    """The :class:`~tpil.envs.adapter.Cameras` of a Meta-World env for one rig."""

    def __init__(self, env: Any, rig: str, random_rig: RandomRig | None = None) -> None:
        import mujoco

        self.mujoco, self.env, self.rig = mujoco, env, rig
        self.model = env.model
        self.model.vis.quality.offsamples = 0  # no multisampling (the model asks for 4)
        self.random_rig = random_rig or RandomRig()
        self.cull = True  # drop the geoms outside a camera's view before drawing (the same image, sooner)
        self.free: list[dict[str, Any]] = []
        if rig == "random":
            self.names: tuple[str, ...] = ()
            self.free = self.random_rig.draw(np.random.default_rng(0))  # until the first reset
        else:
            self.names = FIXED_RIG if rig == "train" else tuple(n.strip() for n in rig.split(","))
        self._renderers: dict[tuple[int, int], Any] = {}  # (camera index, FPV = -1; size) -> renderer
        if not _LIVE:
            atexit.unregister(_close_all)
            atexit.register(_close_all)  # after MuJoCo's handlers: atexit runs last-registered first
        _LIVE.add(self)

    def __len__(self) -> int:
        return len(self.free) if self.rig == "random" else len(self.names)

    def _renderer(self, key: int, size: int) -> Any:
        r = self._renderers.get((key, size))
        if r is None:
            g = self.model.vis.global_
            g.offwidth, g.offheight = size, size  # the buffer the renderer's context allocates
            r = self.mujoco.Renderer(self.model, size, size)
            for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX"):
                r.scene.flags[getattr(self.mujoco.mjtRndFlag, flag)] = 0
            self._renderers[(key, size)] = r
        return r

    def _free_camera(self, spec: dict[str, Any]) -> Any:
        cam = self.mujoco.MjvCamera()
        cam.type = self.mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = spec["lookat"]
        cam.azimuth, cam.elevation, cam.distance = spec["azimuth"], spec["elevation"], spec["distance"]
        return cam

    def _render(self, key: int, size: int) -> Any:
        r = self._renderer(key, size)
        if key < 0:
            r.update_scene(self.env.data, camera=FPV_CAMERA)
        elif self.rig == "random":
            self.model.vis.global_.fovy = self.free[key]["fovy"]  # a free camera's field of view
            r.update_scene(self.env.data, camera=self._free_camera(self.free[key]))
        else:
            r.update_scene(self.env.data, camera=self.names[key])
        if self.cull:
            cull_outside_view(r.scene, r.width / r.height)
        return r

    def fpv(self, size: int) -> np.ndarray:
        return np.asarray(self._render(-1, size).render())

    def tpv(self, view: int, size: int) -> np.ndarray:
        return np.asarray(self._render(view, size).render())

    def describe(self) -> list[dict[str, Any]]:
        """Each TPV camera's record: its name and field of view (fixed rigs) or its drawn pose (random),
        with its OpenGL view and projection matrices."""
        near = self.model.vis.map.znear * self.model.stat.extent
        far = self.model.vis.map.zfar * self.model.stat.extent
        out = []
        for k in range(len(self)):
            if self.rig == "random":
                record = dict(self.free[k])
                pos, forward, up = _free_pose(record)
            else:
                i = self.mujoco.mj_name2id(self.model, self.mujoco.mjtObj.mjOBJ_CAMERA, self.names[k])
                record = {"name": self.names[k], "fovy": float(self.model.cam_fovy[i])}
                xmat = np.asarray(self.env.data.cam_xmat[i]).reshape(3, 3)  # columns: the camera's axes
                pos, forward, up = np.asarray(self.env.data.cam_xpos[i]), -xmat[:, 2], xmat[:, 1]
            record["view_matrix"] = _look_at(pos, forward, up)
            record["projection_matrix"] = _perspective(record["fovy"], near, far)
            out.append(record)
        return out

    def redraw(self, rng: np.random.Generator) -> None:
        if self.rig == "random":
            self.free = self.random_rig.draw(rng)

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()
