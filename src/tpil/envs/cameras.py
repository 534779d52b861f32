"""Cameras: fixed third-person cameras (TPV) and a first-person camera mounted on a moving link (FPV)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from tpil.envs._quiet import pybullet as p
from tpil.envs.sim import Sim

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class CameraSpec:
    """A fixed camera looking at ``target`` from ``distance`` metres, at ``yaw``/``pitch`` degrees.

    Yaw is measured about the world z axis (0 looks along +y from -y... as PyBullet defines it), pitch below
    zero looks down.
    """

    target: Vec3
    distance: float
    yaw: float
    pitch: float
    fov: float = 60.0
    near: float = 0.02
    far: float = 5.0

    def view_matrix(self) -> tuple[float, ...]:
        return tuple(
            p.computeViewMatrixFromYawPitchRoll(
                cameraTargetPosition=self.target,
                distance=self.distance,
                yaw=self.yaw,
                pitch=self.pitch,
                roll=0.0,
                upAxisIndex=2,
            )
        )

    def projection_matrix(self) -> tuple[float, ...]:
        return projection_matrix(self.fov, self.near, self.far)

    def position(self) -> np.ndarray:
        """World position of the camera's eye (for storing and plotting the rig)."""
        view = np.asarray(self.view_matrix(), dtype=np.float64).reshape(4, 4).T  # column-major -> 4x4
        rot, trans = view[:3, :3], view[:3, 3]
        return -rot.T @ trans


def projection_matrix(fov: float, near: float, far: float) -> tuple[float, ...]:
    return tuple(p.computeProjectionMatrixFOV(fov=fov, aspect=1.0, nearVal=near, farVal=far))


def rig_to_json(rig: Sequence[CameraSpec | Mapping[str, Any]]) -> str:
    """A rig as JSON: each camera a :class:`CameraSpec`, or an adapted env's record of its own."""
    return json.dumps([asdict(c) if isinstance(c, CameraSpec) else dict(c) for c in rig])


def rig_from_json(text: str) -> tuple[CameraSpec, ...]:
    return tuple(CameraSpec(**{**d, "target": tuple(d["target"])}) for d in json.loads(text))


def ring_rig(
    target: Vec3,
    yaws: tuple[float, ...],
    pitches: tuple[float, ...],
    distances: tuple[float, ...],
    fov: float = 60.0,
) -> tuple[CameraSpec, ...]:
    """Cameras on a ring around ``target``; the i-th camera takes the i-th yaw, pitch and distance."""
    if not len(yaws) == len(pitches) == len(distances):
        raise ValueError("yaws, pitches and distances must have the same length")
    return tuple(
        CameraSpec(target=target, distance=d, yaw=y, pitch=pt, fov=fov)
        for y, pt, d in zip(yaws, pitches, distances, strict=True)
    )


@dataclass(frozen=True)
class EgoCamera:
    """A camera rigidly mounted on a link: it moves with the link (egomotion).

    ``offset``, ``forward`` and ``up`` are expressed in the link's frame.
    """

    offset: Vec3
    forward: Vec3
    up: Vec3
    fov: float = 75.0
    near: float = 0.01
    far: float = 3.0

    def view_matrix(self, link_position: Vec3, link_orientation: tuple[float, ...]) -> tuple[float, ...]:
        rot = np.asarray(p.getMatrixFromQuaternion(link_orientation), dtype=np.float64).reshape(3, 3)
        eye = np.asarray(link_position) + rot @ np.asarray(self.offset)
        fwd = rot @ np.asarray(self.forward)
        up = rot @ np.asarray(self.up)
        return tuple(p.computeViewMatrix(eye.tolist(), (eye + fwd).tolist(), up.tolist()))

    def projection_matrix(self) -> tuple[float, ...]:
        return projection_matrix(self.fov, self.near, self.far)


class TPVRig:
    """Third-person cameras with their view and projection matrices computed once."""

    def __init__(self, cameras: tuple[CameraSpec, ...]) -> None:
        self.cameras = tuple(cameras)
        self.views = [cam.view_matrix() for cam in self.cameras]
        self.projections = [cam.projection_matrix() for cam in self.cameras]

    def __len__(self) -> int:
        return len(self.cameras)

    def render(self, sim: Sim, size: int, views: list[int] | None = None) -> np.ndarray:
        """(V, S, S, 3) uint8 images of all cameras, or of the listed ones."""
        idx = range(len(self.cameras)) if views is None else views
        return np.stack([sim.render(self.views[i], self.projections[i], size) for i in idx])

    def view_matrices(self) -> np.ndarray:
        """(V, 16) column-major OpenGL view matrices."""
        return np.asarray(self.views, dtype=np.float32)

    def projection_matrices(self) -> np.ndarray:
        return np.asarray(self.projections, dtype=np.float32)


class TPVRigViews:
    """The third-person part of an env's API, for envs that hold ``self.rig``, ``self.sim`` and
    ``self.image_size``."""

    rig: TPVRig
    sim: Sim
    image_size: int

    def render_tpv(self, views: list[int] | None = None, size: int | None = None) -> np.ndarray:
        """Images of the env's TPV cameras (all, or the listed ones), (V, S, S, 3) uint8."""
        return self.rig.render(self.sim, size or self.image_size, views)

    def tpv_view_matrices(self) -> np.ndarray:
        return self.rig.view_matrices()

    def tpv_projection_matrices(self) -> np.ndarray:
        return self.rig.projection_matrices()
