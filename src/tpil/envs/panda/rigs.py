"""The Panda desk's third-person rigs: the 9 fixed training cameras, 9 unseen ones, and a random rig whose
9 poses are drawn anew for every trajectory from a distribution around the workspace."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from tpil.envs.cameras import CameraSpec, ring_rig
from tpil.envs.panda.robot import TRAY_CENTER, TRAY_FLOOR_TOP

RIG_TARGET = (0.45, 0.0, 0.12)  # where every fixed camera looks: above the tray, towards the arm
TRAY_HALF = 0.16  # the tray's walls are 16 cm from its centre


def default_tpv_rig() -> tuple[CameraSpec, ...]:
    """The 9 fixed third-person cameras shared by every trajectory: three rings of three around the tray."""
    yaws = (30.0, 90.0, 150.0, 0.0, 60.0, 120.0, 180.0, 45.0, 135.0)
    pitches = (-20.0, -25.0, -20.0, -35.0, -40.0, -40.0, -35.0, -60.0, -60.0)
    distances = (1.05, 1.0, 1.05, 1.0, 0.95, 0.95, 1.0, 0.9, 0.9)
    return ring_rig(RIG_TARGET, yaws, pitches, distances)


def unseen_tpv_rig() -> tuple[CameraSpec, ...]:
    """9 cameras at poses the training rig does not have, for measuring generalisation to new views
    (``--rig unseen``): yaws between the training ones and two outside its 0..180 degree half ring,
    pitches shallower (-15) and steeper (-70) than any training camera's (-20..-60), distances nearer
    (0.8 m) and farther (1.15 m) than its 0.9..1.05 m."""
    yaws = (15.0, 75.0, 105.0, 165.0, -20.0, 200.0, 45.0, 135.0, 90.0)
    pitches = (-30.0, -30.0, -30.0, -30.0, -15.0, -15.0, -50.0, -50.0, -70.0)
    distances = (1.15, 0.85, 0.85, 1.15, 1.0, 1.0, 1.1, 1.1, 0.8)
    return ring_rig(RIG_TARGET, yaws, pitches, distances)


Range = tuple[float, float]


@dataclass(frozen=True)
class RandomRig:
    """The distribution of ``--rig random``: each trajectory's ``cameras`` poses, drawn independently.

    Camera ``k``'s yaw is uniform in the ``k``-th of ``cameras`` equal slices of ``yaw`` (so the cameras of
    one trajectory spread around the desk); pitch, distance and field of view are uniform in their ranges;
    the look-at point is :data:`RIG_TARGET` moved by up to ``jitter`` metres along each axis. The default
    ranges hold the training rig (yaw 0..180, pitch -20..-60, 0.9..1.05 m, 60 degrees) and the unseen rig
    (-20..200, -15..-70, 0.8..1.15 m) with a margin.

    :param yaw: degrees about the world z axis (PyBullet's convention: 90 looks along -x, from the front).
    :param pitch: degrees, below zero looks down.
    :param distance: metres from the look-at point.
    :param jitter: metres, the half-width of the look-at point's uniform offset per axis.
    :param fov: vertical field of view, degrees.
    :param cameras: poses per trajectory.
    """

    yaw: Range = (-30.0, 210.0)
    pitch: Range = (-75.0, -12.0)
    distance: Range = (0.75, 1.25)
    jitter: float = 0.05
    fov: Range = (50.0, 70.0)
    cameras: int = 9

    def __post_init__(self) -> None:
        for name in ("yaw", "pitch", "distance", "fov"):
            lo, hi = getattr(self, name)
            if not lo <= hi:  # False for NaN too
                raise ValueError(f"{name}: the low end {lo} is above the high end {hi}")
        if not 0.0 < self.distance[0]:
            raise ValueError(f"distance: must be above 0 m, got {self.distance[0]}")
        if not (1.0 <= self.fov[0] and self.fov[1] <= 170.0):
            raise ValueError(f"fov: must be within 1..170 degrees, got {self.fov}")
        if not 0.0 <= self.jitter:
            raise ValueError(f"jitter: must be 0 m or more, got {self.jitter}")
        if not 1 <= self.cameras:
            raise ValueError(f"cameras: must be at least 1, got {self.cameras}")

    @classmethod
    def from_dict(cls, params: dict[str, Any]) -> RandomRig:
        """The default distribution with ``params`` (``{"yaw": [lo, hi], "jitter": 0.1, ...}``) replaced."""
        known = {f.name: f for f in fields(cls)}
        out: dict[str, Any] = {}
        for name, value in params.items():
            if name not in known:
                raise ValueError(
                    f"{name}: not a parameter of the random rig; choose one of {', '.join(known)}"
                )
            default = getattr(cls(), name)
            if isinstance(default, tuple):
                lo, hi = value if isinstance(value, (list, tuple)) else (value, value)
                out[name] = (float(lo), float(hi))
            else:
                out[name] = type(default)(value)
        return cls(**out)

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    def draw(self, rng: np.random.Generator) -> tuple[CameraSpec, ...]:
        """One trajectory's cameras."""
        cams = []
        lo, hi = self.yaw
        width = (hi - lo) / self.cameras
        for k in range(self.cameras):
            yaw = rng.uniform(lo + k * width, lo + (k + 1) * width)
            target = np.asarray(RIG_TARGET) + rng.uniform(-self.jitter, self.jitter, size=3)
            cams.append(
                CameraSpec(
                    target=(float(target[0]), float(target[1]), float(target[2])),
                    distance=float(rng.uniform(*self.distance)),
                    yaw=float(yaw),
                    pitch=float(rng.uniform(*self.pitch)),
                    fov=float(rng.uniform(*self.fov)),
                )
            )
        return tuple(cams)

    def seeing_share(self, draws: int = 512, seed: int = 0) -> float:
        """The share of ``draws`` cameras from this distribution that see the tray (:func:`sees_tray`)."""
        rng = np.random.default_rng(seed)
        cams = [c for _ in range(max(1, draws // self.cameras)) for c in self.draw(rng)]
        return float(np.mean([sees_tray(c) for c in cams]))

    def blind_parameters(self, least: float = 0.95) -> list[str]:
        """The parameters to blame when fewer than ``least`` of the drawn cameras see the tray: those whose
        default alone brings the share back (all that differ from the default, when none does alone);
        empty when the distribution is fine."""
        if self.seeing_share() >= least:
            return []
        default = RandomRig()
        changed = [f.name for f in fields(self) if getattr(self, f.name) != getattr(default, f.name)]
        alone = [n for n in changed if replace(self, **{n: getattr(default, n)}).seeing_share() >= least]
        return alone or changed


def _project(cam: CameraSpec, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalised device coordinates (N, 2) of world ``points`` (N, 3) and their depth in front of the
    camera (N,), positive when in front."""
    view = np.asarray(cam.view_matrix(), dtype=np.float64).reshape(4, 4).T  # column-major -> row-major
    proj = np.asarray(cam.projection_matrix(), dtype=np.float64).reshape(4, 4).T
    hom = np.c_[points, np.ones(len(points))] @ view.T
    clip = hom @ proj.T
    return clip[:, :2] / clip[:, 3:4], -hom[:, 2]


def sees_tray(cam: CameraSpec, min_span: float = 0.15) -> bool:
    """Whether ``cam`` shows the tray: its eye above the desk, the tray's centre and its four corners in
    front of it, the centre inside the image, and the tray at least ``min_span`` of the image across
    (0.15: 10 pixels of a 64-pixel frame). Occlusion by the arm is not checked."""
    if cam.position()[2] <= TRAY_FLOOR_TOP:
        return False
    cx, cy = TRAY_CENTER
    z = TRAY_FLOOR_TOP
    pts = np.array(
        [[cx, cy, z]] + [[cx + sx * TRAY_HALF, cy + sy * TRAY_HALF, z] for sx in (-1, 1) for sy in (-1, 1)]
    )
    ndc, depth = _project(cam, pts)
    if not np.all(depth > cam.near):
        return False
    if not np.all(np.abs(ndc[0]) < 1.0):
        return False
    span = float((ndc[1:].max(axis=0) - ndc[1:].min(axis=0)).max()) / 2.0  # the image is 2 wide in NDC
    return math.isfinite(span) and span >= min_span


RIGS = {
    "train": default_tpv_rig,
    "unseen": unseen_tpv_rig,
}  # the fixed ones; "random" is drawn per trajectory
