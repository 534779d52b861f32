"""The Panda's static world (desk, tray) and the graspable object."""

from __future__ import annotations

from tpil.envs.panda.robot import OBJECT_HALF, TRAY_CENTER, TRAY_FLOOR_TOP
from tpil.envs.sim import Sim


class PandaScene:
    """Static world: desk and tray; plus the graspable object."""

    def __init__(self, sim: Sim) -> None:
        c = sim.client
        tx, ty = TRAY_CENTER
        # No floor below the desk: a screen-filling box costs TinyRenderer ~0.26 ms a 64x64 frame (measured)
        sim.create_box((0.55, 0.45, 0.02), (0.35, 0.0, -0.02), (0.62, 0.45, 0.28, 1))  # desk, top at z=0
        floor_half = TRAY_FLOOR_TOP / 2
        sim.create_box(
            (0.16, 0.16, floor_half), (tx, ty, floor_half), (0.3, 0.45, 0.7, 1), lateral_friction=1.0
        )
        wall_h, wall_t = 0.025, 0.005
        tray_rgba = (0.25, 0.38, 0.62, 1)
        for sx, sy, hx, hy in (
            (1, 0, wall_t, 0.16),
            (-1, 0, wall_t, 0.16),
            (0, 1, 0.16, wall_t),
            (0, -1, 0.16, wall_t),
        ):
            pos = (tx + sx * 0.16, ty + sy * 0.16, TRAY_FLOOR_TOP + wall_h)
            sim.create_box((hx, hy, wall_h), pos, tray_rgba)
        self.object = sim.create_box(
            (OBJECT_HALF, OBJECT_HALF, OBJECT_HALF),
            (tx, ty, TRAY_FLOOR_TOP + OBJECT_HALF),
            (0.9, 0.15, 0.1, 1),
            mass=0.05,
            lateral_friction=1.5,
        )
        c.changeDynamics(self.object, -1, spinningFriction=0.003, rollingFriction=0.0001)
