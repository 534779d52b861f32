"""A thin PyBullet wrapper: one DIRECT client per environment, CPU TinyRenderer, scene building helpers."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import numpy as np
import pybullet as p
from pybullet_utils import bullet_client

from tpil.envs._quiet import c_stdout_silenced

Vec3 = tuple[float, float, float]
RGBA = tuple[float, float, float, float]


class Sim:
    """Owns a PyBullet physics client in DIRECT mode (no GUI, no OpenGL) and renders with TinyRenderer.

    :param timestep: physics step in seconds.
    :param substeps: physics steps per environment step.
    """

    def __init__(self, timestep: float = 1.0 / 240.0, substeps: int = 10) -> None:
        with c_stdout_silenced():
            self.client = bullet_client.BulletClient(connection_mode=p.DIRECT)
        self.timestep = timestep
        self.substeps = substeps
        self.reset()

    def reset(self) -> None:
        """Empty the world (bodies, constraints, caches) and set gravity and the time step again."""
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

    def render(self, view: Sequence[float], projection: Sequence[float], size: int) -> np.ndarray:
        """Render an RGB image with the CPU TinyRenderer.

        :return: uint8 array of shape (size, size, 3).
        """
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
