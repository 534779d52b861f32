"""A thin PyBullet wrapper: one DIRECT client per environment, CPU TinyRenderer, scene building helpers."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np

from tpil.envs._quiet import bullet_client, c_stdout_silenced
from tpil.envs._quiet import pybullet as p

Vec3 = tuple[float, float, float]
RGBA = tuple[float, float, float, float]
_CORNER = np.array(list(np.ndindex(2, 2, 2)))  # (8, 3): which of (lo, hi) each corner of a box takes per axis
_AXIS = np.arange(3)


class CachedClient(bullet_client.BulletClient):
    """``BulletClient`` that binds each PyBullet function to its client once, not on every call: the stock
    ``__getattr__`` runs ``inspect.isbuiltin`` and builds a ``functools.partial`` per call, about 5 us, and an
    env step makes some 35 calls (measured: 3% of a Panda step)."""

    def __getattr__(self, name: str) -> Any:
        attribute = super().__getattr__(name)
        if name != "disconnect":
            object.__setattr__(self, name, attribute)  # found in __dict__ from now on
        return attribute


class Sim:
    """Owns a PyBullet physics client in DIRECT mode (no GUI, no OpenGL) and renders with TinyRenderer.

    :param timestep: physics step in seconds.
    :param substeps: physics steps per environment step.
    """

    def __init__(self, timestep: float = 1.0 / 240.0, substeps: int = 10) -> None:
        with c_stdout_silenced():
            self.client = CachedClient(connection_mode=p.DIRECT)
        self.timestep = timestep
        self.substeps = substeps
        self.reset()

    def reset(self) -> None:
        """Empty the world (bodies, constraints, caches) and set gravity and the time step again."""
        self.cullable: dict[tuple[int, int], RGBA] = {}
        self._hidden: set[tuple[int, int]] = set()
        self.client.resetSimulation()
        self.client.setTimeStep(self.timestep)
        self.client.setGravity(0.0, 0.0, -9.81)

    @property
    def dt(self) -> float:
        """Seconds of simulated time per environment step."""
        return self.timestep * self.substeps

    @contextmanager
    def no_rendering(self) -> Iterator[None]:
        """Switch rendering off while a scene is built (matters for GUI clients, harmless in DIRECT)."""
        self.client.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 0)
        try:
            yield
        finally:
            self.client.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 1)

    def create_box(
        self,
        half_extents: Vec3,
        position: Vec3,
        rgba: RGBA,
        mass: float = 0.0,
        lateral_friction: float | None = None,
    ) -> int:
        """Create a box body; mass 0 makes it static. Returns the body id."""
        c = self.client
        col = c.createCollisionShape(p.GEOM_BOX, halfExtents=half_extents)
        vis = c.createVisualShape(p.GEOM_BOX, halfExtents=half_extents, rgbaColor=rgba)
        body = c.createMultiBody(
            baseMass=mass, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis, basePosition=position
        )
        if lateral_friction is not None:
            c.changeDynamics(body, -1, lateralFriction=lateral_friction)
        return int(body)

    def step(self) -> None:
        """Advance the physics by one environment step (``substeps`` physics steps)."""
        for _ in range(self.substeps):
            self.client.stepSimulation()

    def add_cullable(self, body: int, link: int, rgba: RGBA) -> None:
        """Let :meth:`render` skip drawing ``link`` of ``body`` (whose visual shape has colour ``rgba`` and
        lies inside its collision AABB) for a camera whose view frustum the link's AABB is wholly outside of:
        such a link draws no pixel, so the image is the same, and TinyRenderer skips a transparent shape."""
        self.cullable[(body, link)] = rgba

    def _cull(self, view: Sequence[float], projection: Sequence[float]) -> None:
        """Hide the cullable links outside this camera's frustum, show the others (only changes are sent)."""
        clip = np.asarray(projection, dtype=np.float64).reshape(4, 4).T @ np.asarray(view).reshape(4, 4).T
        keys = list(self.cullable)
        aabb = self.client.getAABB
        boxes = np.array([aabb(body, link) for body, link in keys])  # (K, 2, 3): lo, hi
        corners = boxes[:, _CORNER, _AXIS]  # (K, 8, 3)
        c = corners @ clip[:, :3].T + clip[:, 3]  # (K, 8, 4) clip coordinates: inside iff -w <= x, y, z <= w
        xyz, w = c[..., :3], c[..., 3:]
        out = ((xyz < -w).all(axis=1) | (xyz > w).all(axis=1)).any(axis=1)  # all 8 beyond one of 6 planes
        hide = {key for key, o in zip(keys, out, strict=True) if o}
        for key in hide ^ self._hidden:
            self.client.changeVisualShape(*key, rgbaColor=(1, 1, 1, 0) if key in hide else self.cullable[key])
        self._hidden = hide

    def render(self, view: Sequence[float], projection: Sequence[float], size: int) -> np.ndarray:
        """Render an RGB image with the CPU TinyRenderer.

        :return: uint8 array of shape (size, size, 3).
        """
        if self.cullable:
            self._cull(view, projection)
        _, _, rgba, _, _ = self.client.getCameraImage(
            size,
            size,
            viewMatrix=view,
            projectionMatrix=projection,
            renderer=p.ER_TINY_RENDERER,
            flags=p.ER_NO_SEGMENTATION_MASK,
            shadow=0,
        )
        img = np.asarray(rgba, dtype=np.uint8).reshape(size, size, 4)
        return np.ascontiguousarray(img[:, :, :3])

    def close(self) -> None:
        try:
            self.client.disconnect()
        except p.error:  # already disconnected
            pass
