"""``tpil/BlockWorldReach-v0``: a Minecraft-like voxel world, the stand-in for the paper's Minecraft task.

Minecraft itself (Project Malmo / MineRL) needs JDK 8 and downloads at build time, which these machines
cannot do; this world is drawn with the same PyBullet TinyRenderer as the Panda env. It keeps what the
paper's task needs: a first-person view from the player's eyes without UI, egomotion from 6 discrete
actions (forward, backward, strafe left, strafe right, turn left, turn right; |A| = 6), a blocky player
avatar that third-person cameras see, a pillar of blue "diamond" blocks at a random place, and 8
third-person cameras whose poses are drawn anew for every episode.

Blocks are 1 m. The arena is ``ARENA`` x ``ARENA`` blocks of grass with a stone wall around it and a few
trees; the player moves kinematically (``MOVE`` m per step, ``TURN`` degrees per turn) and collides with
walls, trees and the pillar (a move into a block is cancelled). Success: the player within one block of the
pillar's nearest face.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

from tpil.envs._quiet import pybullet as p
from tpil.envs.base import MultiViewEnv, cached_file
from tpil.envs.cameras import CameraSpec, TPVRig
from tpil.envs.sim import Sim

ARENA = 12  # blocks per side; cells (i, j) with 0 <= i, j < ARENA, centre at (i + 0.5, j + 0.5)
MOVE = 0.35
TURN = 15.0
EYE = 1.6
RADIUS = 0.3  # player's footprint
ACTIONS = ("forward", "backward", "strafe_left", "strafe_right", "turn_left", "turn_right")
N_TREES = 5
N_TPV = 8
TPV_FOV = 60.0  # degrees, vertical


def _texture(kind: str, cells: int, px: int = 8, seed: int = 0) -> np.ndarray:
    """A blocky texture: ``cells`` x ``cells`` blocks of ``px`` pixels with per-pixel noise and edges."""
    rng = np.random.default_rng(seed)
    base = {
        "grass": (86, 150, 60),
        "stone": (120, 120, 125),
        "dirt": (125, 90, 55),
        "diamond": (60, 200, 235),
        "leaves": (50, 120, 40),
        "wood": (100, 70, 40),
    }[kind]
    n = cells * px
    img = np.clip(np.asarray(base)[None, None, :] + rng.normal(0, 12, (n, n, 1)), 0, 255)
    img[::px, :, :] *= 0.6
    img[:, ::px, :] *= 0.6
    return img.astype(np.uint8)


def _load_texture(sim: Sim, kind: str, cells: int) -> int:
    import imageio.v2 as imageio

    path = cached_file(
        f"tpil-block-{kind}-{cells}-{os.getuid()}.png", lambda t: imageio.imwrite(t, _texture(kind, cells))
    )
    return int(sim.client.loadTexture(path))


@dataclass(frozen=True)
class BlockState:
    """Privileged per-step state."""

    player_position: np.ndarray  # (3,) x, y of the feet, z = 0
    player_yaw: float  # degrees, 0 looks along +x
    pillar_position: np.ndarray  # (3,) centre of the pillar's base block
    distance: float  # from the player to the pillar's nearest face (m)
    is_success: bool
    continuous_reward: float


class BlockWorldReachEnv(MultiViewEnv[np.int64]):
    """Reach the diamond pillar. Observation: FPV RGB (S, S, 3) uint8; actions ``Discrete(6)``.

    :param image_size: image side (>= 16). :param max_steps: episode length.
    :param terminate_on_success: end the episode when the pillar is reached.
    :param observation: ``"fpv"`` (the player's camera image) or ``"state"``: the privileged vector of
        :func:`privileged_vector` and no rendering; for the PPO ceiling only.
    :param render_mode: ``"rgb_array"``: :meth:`render` returns a fixed overview camera.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    tpv_rig: str = "per-trajectory"  # camera poses drawn anew at every reset
    # demonstrations end on the first frame at the pillar: past it the expert can only turn on the spot,
    # which changes the FPV completely while the TPVs stay still (no state to align)
    demo_after_success: ClassVar[int | None] = 0

    def __init__(
        self,
        image_size: int = 64,
        max_steps: int = 100,
        terminate_on_success: bool = False,
        observation: str = "fpv",
        render_mode: str | None = None,
        render_size: int = 256,
    ) -> None:
        self._init_common(image_size, max_steps, terminate_on_success, render_mode, render_size)
        if observation not in ("fpv", "state"):
            raise ValueError(f"observation must be 'fpv' or 'state', got {observation!r}")
        self.observation = observation
        self.observation_space = spaces.Box(0, 255, (self.image_size, self.image_size, 3), dtype=np.uint8)
        if observation == "state":
            self.observation_space = spaces.Box(-np.inf, np.inf, (STATE_DIM,), dtype=np.float32)
        self.action_space = spaces.Discrete(len(ACTIONS))
        self.sim = Sim(timestep=1.0 / 240.0, substeps=1)
        self._fpv_projection = tuple(p.computeProjectionMatrixFOV(70.0, 1.0, 0.05, 40.0))
        self.tpv_cameras: tuple[CameraSpec, ...] = ()
        self.rig = TPVRig(())
        self._textures: dict[str, int] = {}
        self._built = False
        self.pos = np.zeros(2)
        self.yaw = 0.0
        self.pillar = np.zeros(2, dtype=np.int64)
        self.blocked: set[tuple[int, int]] = set()
        self._continuous = 0.0
        self.reset(seed=0)

    # --- world -------------------------------------------------------------------------------------
    def _build(self, trees: list[tuple[int, int]], pillar: tuple[int, int]) -> None:
        sim = self.sim
        sim.reset()
        c = sim.client
        with sim.no_rendering():
            # resetSimulation drops textures too: load them again (from the cached PNGs) for every world
            self._textures = {
                k: _load_texture(sim, k, n)
                for k, n in (("grass", ARENA), ("stone", 4), ("diamond", 1), ("leaves", 1), ("wood", 1))
            }
            half = ARENA / 2
            ground = sim.create_box((half, half, 0.5), (half, half, -0.5), (1, 1, 1, 1))
            c.changeVisualShape(ground, -1, textureUniqueId=self._textures["grass"])
            for cx, cy, hx, hy in (
                (half, -0.5, half + 1, 0.5),
                (half, ARENA + 0.5, half + 1, 0.5),
                (-0.5, half, 0.5, half),
                (ARENA + 0.5, half, 0.5, half),
            ):
                wall = sim.create_box((hx, hy, 1.0), (cx, cy, 1.0), (1, 1, 1, 1))
                c.changeVisualShape(wall, -1, textureUniqueId=self._textures["stone"])
            for i, j in trees:
                trunk = sim.create_box((0.5, 0.5, 1.0), (i + 0.5, j + 0.5, 1.0), (1, 1, 1, 1))
                c.changeVisualShape(trunk, -1, textureUniqueId=self._textures["wood"])
                leaves = sim.create_box((1.0, 1.0, 0.75), (i + 0.5, j + 0.5, 2.75), (1, 1, 1, 1))
                c.changeVisualShape(leaves, -1, textureUniqueId=self._textures["leaves"])
            pi, pj = pillar
            for k in range(3):
                block = sim.create_box((0.5, 0.5, 0.5), (pi + 0.5, pj + 0.5, k + 0.5), (1, 1, 1, 1))
                c.changeVisualShape(block, -1, textureUniqueId=self._textures["diamond"])
            self.avatar = self._make_avatar()
        self._built = True

    def _make_avatar(self) -> int:
        """Head, body, two arms, two legs: one body with six box visuals (the player's skin colours)."""
        c = self.sim.client
        parts = [  # half extents, offset from the feet, colour
            ((0.22, 0.22, 0.22), (0.0, 0.0, 1.53), (0.85, 0.65, 0.5, 1)),  # head
            ((0.12, 0.25, 0.36), (0.0, 0.0, 0.95), (0.2, 0.6, 0.75, 1)),  # body
            ((0.1, 0.1, 0.36), (0.0, 0.35, 0.95), (0.85, 0.65, 0.5, 1)),  # left arm
            ((0.1, 0.1, 0.36), (0.0, -0.35, 0.95), (0.85, 0.65, 0.5, 1)),  # right arm
            ((0.11, 0.11, 0.3), (0.0, 0.13, 0.3), (0.25, 0.25, 0.6, 1)),  # left leg
            ((0.11, 0.11, 0.3), (0.0, -0.13, 0.3), (0.25, 0.25, 0.6, 1)),  # right leg
        ]
        vis = c.createVisualShapeArray(
            shapeTypes=[p.GEOM_BOX] * len(parts),
            halfExtents=[h for h, _, _ in parts],
            visualFramePositions=[o for _, o, _ in parts],
            rgbaColors=[col for _, _, col in parts],
        )
        return int(c.createMultiBody(baseMass=0, baseVisualShapeIndex=vis, basePosition=(0, 0, 0)))

    def _draw_tpv_rig(self) -> tuple[CameraSpec, ...]:
        """8 cameras at random yaw (spread around), pitch and distance, framing the episode's play area:
        aimed near the midpoint of the player's start and the pillar, at a distance at which both stay in
        view. Framing the arena as a whole instead leaves the player a 3-pixel figure at 64x64."""
        r = self.np_random
        base = r.uniform(0, 360)
        mid = (self.pos + (self.pillar + 0.5)) / 2.0
        half_span = float(np.linalg.norm((self.pillar + 0.5) - self.pos)) / 2.0 + 1.5
        fit = half_span / math.tan(math.radians(TPV_FOV / 2.0))
        cams = []
        for k in range(N_TPV):
            yaw = base + k * 360.0 / N_TPV + r.uniform(-15, 15)
            target = (float(mid[0] + r.uniform(-0.75, 0.75)), float(mid[1] + r.uniform(-0.75, 0.75)), 0.5)
            cams.append(
                CameraSpec(
                    target=target,
                    distance=float(np.clip(fit * r.uniform(1.1, 1.3), 5.0, 14.0)),
                    yaw=float(yaw),
                    pitch=float(r.uniform(-60, -35)),
                    fov=TPV_FOV,
                    near=0.1,
                    far=60.0,
                )
            )
        return tuple(cams)

    # --- gymnasium API -----------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        r = self.np_random
        # player in the first quarter, pillar in the last half, trees in between but not on either
        start = np.array([r.uniform(1.5, 3.5), r.uniform(1.5, ARENA - 1.5)])
        pillar = (int(r.integers(ARENA // 2 + 1, ARENA - 1)), int(r.integers(1, ARENA - 1)))
        trees: list[tuple[int, int]] = []
        while len(trees) < N_TREES:
            cell = (int(r.integers(4, ARENA - 1)), int(r.integers(0, ARENA)))
            if cell == pillar or cell in trees or abs(cell[0] - pillar[0]) + abs(cell[1] - pillar[1]) < 2:
                continue
            trees.append(cell)
        self.pillar = np.asarray(pillar, dtype=np.int64)
        self.blocked = set(trees) | {pillar}
        self.trees = trees
        self.pos = start
        self.yaw = float(r.uniform(-60, 60))
        self._build(trees, pillar)
        self.tpv_cameras = self._draw_tpv_rig()
        self.rig = TPVRig(self.tpv_cameras)
        self._place_avatar()
        self._steps = 0
        self._start_progress(self._distance())
        self._continuous = self._progress(self._distance())
        return self._obs(), self._info(self.state())

    def step(self, action: np.int64 | int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = int(action)
        if not 0 <= a < len(ACTIONS):
            raise ValueError(f"action must be in [0, {len(ACTIONS) - 1}], got {a}")
        name = ACTIONS[a]
        if name.startswith("turn"):
            self.yaw += TURN if name == "turn_left" else -TURN
        else:
            th = math.radians(self.yaw)
            fwd, left = np.array([math.cos(th), math.sin(th)]), np.array([-math.sin(th), math.cos(th)])
            move = {"forward": fwd, "backward": -fwd, "strafe_left": left, "strafe_right": -left}[name] * MOVE
            cand = self.pos + move
            if self._free(cand):
                self.pos = cand
        self._place_avatar()
        self._steps += 1
        self._continuous = self._progress(self._distance())
        s = self.state()
        reward = -0.1 * s.distance + 10.0 * float(s.is_success)
        terminated = bool(self.terminate_on_success and s.is_success)
        return self._obs(), float(reward), terminated, self._steps >= self.max_steps, self._info(s)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        cam = CameraSpec(
            target=(ARENA / 2, ARENA / 2, 0.0),
            distance=16.0,
            yaw=-90.0,
            pitch=-60.0,
            fov=60.0,
            near=0.1,
            far=60.0,
        )
        return self.sim.render(cam.view_matrix(), cam.projection_matrix(), self.render_size)

    # --- geometry ----------------------------------------------------------------------------------
    def _free(self, xy: np.ndarray) -> bool:
        """No overlap of the player's footprint (a disc) with walls, trees or the pillar."""
        if not (RADIUS <= xy[0] <= ARENA - RADIUS and RADIUS <= xy[1] <= ARENA - RADIUS):
            return False
        for i, j in self.blocked:
            nx, ny = min(max(xy[0], i), i + 1), min(max(xy[1], j), j + 1)
            if (xy[0] - nx) ** 2 + (xy[1] - ny) ** 2 < RADIUS**2:
                return False
        return True

    def _distance(self) -> float:
        i, j = self.pillar
        nx, ny = min(max(self.pos[0], i), i + 1), min(max(self.pos[1], j), j + 1)
        return float(math.hypot(self.pos[0] - nx, self.pos[1] - ny))

    def _place_avatar(self) -> None:
        orn = p.getQuaternionFromEuler((0, 0, math.radians(self.yaw)))
        self.sim.client.resetBasePositionAndOrientation(self.avatar, (self.pos[0], self.pos[1], 0.0), orn)

    # --- cameras -----------------------------------------------------------------------------------
    def render_fpv(self, size: int | None = None) -> np.ndarray:
        th = math.radians(self.yaw)
        eye = (self.pos[0] + 0.25 * math.cos(th), self.pos[1] + 0.25 * math.sin(th), EYE)
        target = (eye[0] + math.cos(th), eye[1] + math.sin(th), EYE - 0.25)
        view = tuple(p.computeViewMatrix(eye, target, (0, 0, 1)))
        return self.sim.render(view, self._fpv_projection, size or self.image_size)

    # --- state -------------------------------------------------------------------------------------
    def _obs(self) -> np.ndarray:
        if self.observation == "state":
            return privileged_vector(self.state(), self.trees)
        return self.render_fpv()

    def state(self) -> BlockState:
        d = self._distance()
        i, j = self.pillar
        return BlockState(
            player_position=np.array([self.pos[0], self.pos[1], 0.0]),
            player_yaw=float(self.yaw),
            pillar_position=np.array([i + 0.5, j + 0.5, 0.5]),
            distance=d,
            is_success=d <= 1.0,
            continuous_reward=self._continuous,
        )

    @staticmethod
    def _info(s: BlockState) -> dict[str, Any]:
        yaw = math.radians(s.player_yaw)
        proprio = np.array([s.player_position[0], s.player_position[1], math.cos(yaw), math.sin(yaw)])
        return {
            "is_success": s.is_success,
            "distance": s.distance,
            "continuous_reward": s.continuous_reward,
            "proprio": proprio.astype(np.float32),  # the player's own position and heading
        }


STATE_DIM = 9 + 2 * N_TREES


def privileged_vector(s: BlockState, trees: list[tuple[int, int]]) -> np.ndarray:
    """The player's position, heading (cos, sin) and the pillar's centre, the pillar's offset in the
    player's own frame (ahead, left), its distance, and the tree cells' centres: what the oracle expert
    plans with (float32, ``STATE_DIM``)."""
    th = math.radians(s.player_yaw)
    d = s.pillar_position[:2] - s.player_position[:2]
    ahead, left = d[0] * math.cos(th) + d[1] * math.sin(th), -d[0] * math.sin(th) + d[1] * math.cos(th)
    parts: list[np.ndarray] = [
        np.asarray(s.player_position[:2], dtype=np.float64),
        np.array([math.cos(th), math.sin(th)]),
        np.asarray(s.pillar_position[:2], dtype=np.float64),
        np.array([ahead, left, s.distance]),
        np.asarray(trees, dtype=np.float64).reshape(-1) + 0.5,
    ]
    return np.concatenate(parts).astype(np.float32)
