"""Write a trajectory's views side by side as an mp4 (ffmpeg from imageio-ffmpeg) or a GIF (Pillow):
``tpil export-video``."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tpil.data.dataset import Trajectory, open_dataset
from tpil.errors import TpilError
from tpil.outputs import Claim, disk_error


def view_grid(frames: np.ndarray, cols: int | None = None, pad: int = 2) -> np.ndarray:
    """Tile views into one image.

    :param frames: (N, H, W, 3) uint8, the FPV first by convention.
    :return: (rows*(H+pad)-pad, cols*(W+pad)-pad, 3) uint8, padding white.
    """
    n, h, w, _ = frames.shape
    cols = cols or math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    out = np.full((rows * (h + pad) - pad, cols * (w + pad) - pad, 3), 255, dtype=np.uint8)
    for i in range(n):
        r, c = divmod(i, cols)
        out[r * (h + pad) : r * (h + pad) + h, c * (w + pad) : c * (w + pad) + w] = frames[i]
    return out


def trajectory_grid_frames(traj: Trajectory, scale: int = 2) -> np.ndarray:
    """(T, Hg, Wg, 3): per timestep, the FPV followed by every TPV, tiled and upscaled ``scale`` times."""
    fpv = np.asarray(traj.fpv)  # (T, H, W, 3)
    tpv = np.asarray(traj.tpv)  # (V, T, H, W, 3)
    allv = np.concatenate([fpv[None], tpv], axis=0)  # (1+V, T, H, W, 3)
    grids = np.stack([view_grid(allv[:, t]) for t in range(fpv.shape[0])])
    if scale > 1:
        grids = grids.repeat(scale, axis=1).repeat(scale, axis=2)
    return grids


def write_video(frames: np.ndarray, out: str | os.PathLike[str], fps: float) -> Path:
    """Write (T, H, W, 3) uint8 frames to ``out`` (.mp4 or .gif; .png keeps frame 0) atomically."""
    import imageio.v2 as imageio

    path = Path(out)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif", ".png"):
        raise TpilError(f"--out: {path} must end in .mp4, .gif or .png")
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{suffix}")
    try:
        claim = Claim(path).acquire()
        if suffix == ".png":
            imageio.imwrite(tmp, frames[0])
        elif suffix == ".mp4":
            # even sizes for yuv420p
            h, w = frames.shape[1] - frames.shape[1] % 2, frames.shape[2] - frames.shape[2] % 2
            with imageio.get_writer(tmp, fps=fps, codec="libx264", macro_block_size=1, quality=8) as wr:
                for f in frames:
                    wr.append_data(np.ascontiguousarray(f[:h, :w]))  # type: ignore[attr-defined]
        else:
            imageio.mimsave(tmp, list(frames), duration=1000.0 / fps, loop=0)
        os.replace(tmp, path)
        claim.release()
    except OSError as e:
        raise disk_error(e, path) from None
    finally:
        tmp.unlink(missing_ok=True)
    return path


@dataclass(frozen=True)
class ExportVideoConfig:
    """:param file: dataset. :param traj: trajectory name (``tpil info`` lists the count; names are
    ``traj_0000``...). :param out: .mp4 or .gif (default: next to the dataset). :param scale: pixel
    upscaling. :param fps: playback rate (default: the dataset's). :param frame: with a .png ``out``,
    the timestep to draw (default: the middle one)."""

    file: str
    traj: str
    out: str | None = None
    scale: int = 2
    fps: float | None = None
    frame: int | None = None

    def __post_init__(self) -> None:
        if self.scale < 1:
            raise TpilError(f"--scale must be at least 1, got {self.scale}")
        if self.fps is not None and not self.fps > 0:
            raise TpilError(f"--fps must be a positive number, got {self.fps}")


def run_export_video(cfg: ExportVideoConfig) -> None:
    with open_dataset(cfg.file) as ds:
        traj = ds[cfg.traj]
        frames = trajectory_grid_frames(traj, cfg.scale)
        fps = cfg.fps or float(ds.attrs.get("fps", 10.0)) or 10.0
    if cfg.out and cfg.out.lower().endswith(".png"):
        t = frames.shape[0] // 2 if cfg.frame is None else cfg.frame
        if not 0 <= t < frames.shape[0]:
            raise TpilError(f"--frame must be in [0, {frames.shape[0] - 1}] for {cfg.traj}, got {t}")
        frames = frames[t : t + 1]
    out = cfg.out or str(Path(cfg.file).with_name(f"{Path(cfg.file).stem}-{cfg.traj}.mp4"))
    path = write_video(frames, out, fps)
    print(f"wrote {path} ({frames.shape[0]} frames, {frames.shape[2]}x{frames.shape[1]}, FPV + TPV grid)")
