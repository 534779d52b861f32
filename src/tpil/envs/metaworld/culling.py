"""Dropping from a MuJoCo scene the geoms a camera cannot see, before it is drawn.

MuJoCo's ``mjr_render`` draws every geom of the scene; on Mesa's software rasteriser a 64x64 image costs what
its triangles cost, whatever the pixels. A geom wholly outside the camera's view (behind its near plane or
beyond one of its four side planes) draws no pixel when shadows and reflections are off, as tpil's
renderers have them, so dropping it leaves the image the same. The test is conservative: a geom goes when
its bounding sphere (``mjvGeom.modelrbound`` about its centre) lies wholly beyond one plane.

Measured and left out: testing a large mesh's every vertex as well drops the Sawyer hand's own mesh from the
wrist camera (the camera sits just in front of it, inside its sphere), but transforming its 7k vertices
costs more than drawing it saves.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np


@cache
def _geom_fields() -> tuple[str, ...]:
    """Every field of MuJoCo's ``mjvGeom`` (read once, not on every render)."""
    import mujoco

    return tuple(f for f in dir(mujoco.MjvGeom) if not f.startswith("_"))


def beyond_planes(points: np.ndarray, camera: Any, aspect: float) -> np.ndarray:
    """Each point's signed distance (n, 5) beyond the five planes of a perspective MuJoCo camera's view (an
    ``mjvGLCamera`` as ``mjv_updateScene`` leaves it, its image ``aspect`` wide for 1 high): the near plane,
    then right, left, top and bottom. Positive is outside."""
    forward, up = np.asarray(camera.forward, float), np.asarray(camera.up, float)
    rel = np.asarray(points, float) - np.asarray(camera.pos, float)
    x, y, z = rel @ np.cross(forward, up), rel @ up, rel @ forward
    near = float(camera.frustum_near)
    # the side planes' slopes; MuJoCo leaves frustum_width 0 when the image's aspect sets it
    half_h = max(abs(camera.frustum_top), abs(camera.frustum_bottom)) / near
    half_w = half_h * aspect
    if camera.frustum_width:
        half_w = (abs(camera.frustum_center) + camera.frustum_width) / near
    # a side plane through the eye, x = slope * z, at unit normal (1, -slope) / sqrt(1 + slope^2)
    nw, nh = np.sqrt(1.0 + half_w * half_w), np.sqrt(1.0 + half_h * half_h)
    return np.stack([near - z, (x - half_w * z) / nw, (-x - half_w * z) / nw, (y - half_h * z) / nh,
                     (-y - half_h * z) / nh], axis=-1)  # fmt: skip


def outside_view(centres: np.ndarray, radii: np.ndarray, camera: Any, aspect: float) -> np.ndarray:
    """Which spheres (``centres`` (n, 3), ``radii`` (n,)) lie wholly beyond one plane of the camera's view.
    A sphere that touches the view is kept; a radius of 0 (a plane: unbounded) is never outside."""
    return (beyond_planes(centres, camera, aspect) > np.asarray(radii)[:, None]).any(axis=1) & (radii > 0)


def cull_outside_view(scene: Any, aspect: float) -> int:
    """Drop from ``scene`` (after ``mjv_updateScene``) every geom wholly outside its camera's view,
    moving the kept ones to the front; returns how many were kept."""
    import mujoco

    # the scene holds a stereo pair, each eye half the model's ipd (6.8 cm in Meta-World) to a side; a mono
    # image is drawn from their average, as mjr_render draws it
    n, cam = scene.ngeom, mujoco.mjv_averageCamera(scene.camera[0], scene.camera[1])
    if n == 0 or cam.orthographic:
        return n
    geoms = scene.geoms
    centres = np.array([geoms[i].pos for i in range(n)], float)
    radii = np.array([geoms[i].modelrbound for i in range(n)], float)
    keep = np.flatnonzero(~outside_view(centres, radii, cam, aspect))
    fields = _geom_fields()
    for j, i in enumerate(keep):
        if i != j:
            src, dst = geoms[i], geoms[j]
            for name in fields:
                value = getattr(src, name)
                if isinstance(value, np.ndarray):
                    getattr(dst, name)[...] = value
                else:
                    setattr(dst, name, value)
    scene.ngeom = len(keep)
    return len(keep)
