"""Bring your own videos: import synchronized multi-view recordings into the tpil layout, and export it.

Two folder layouts, one folder per trajectory (trajectories sorted by folder name):

- ``ftpv`` (the layout of the authors' later code, 3DTRL): ``<traj>/fpv/<i:06d>.jpg`` and
  ``<traj>/tpv/view_<v:04d>/<i:06d>.jpg`` (``.png`` too; frames sorted by file name);
- ``videos``: ``<traj>/fpv.mp4`` and ``<traj>/tpv_<v>.mp4`` (any container imageio-ffmpeg reads), frames
  synchronized by index.

Frames are made square by a centre crop to the shorter side, then resized to ``size`` with Pillow's
bicubic filter (frames already ``size`` x ``size`` are kept bit-exact). A trajectory whose views differ in
frame count is refused, naming it and the counts, unless ``trim`` cuts every view to the shortest. The
split is seeded by trajectory as ``tpil collect``'s. Imported data has no env (``env_id`` "import"):
training, evaluation and figures work on it; imitation needs an env and says so.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tpil.data.dataset import DatasetWriter, assign_split, open_dataset
from tpil.data.images import square
from tpil.data.summary import format_summary
from tpil.errors import TpilError
from tpil.outputs import export_folder

IMPORT_ENV = "import"
FORMATS = ("ftpv", "videos", "lerobot")
IMAGE_EXT = (".jpg", ".jpeg", ".png")


@dataclass(frozen=True)
class ImportConfig:
    """``tpil import``.

    :param format: ftpv (folders of images), videos (fpv.mp4 and tpv_<v>.mp4 per trajectory) or lerobot (a
        local LeRobot dataset, v2.x or v3.0: docs/dataset.md).
    :param src: the folder holding one folder per trajectory (lerobot: the dataset's root).
    :param fpv: lerobot: the first-person camera's feature key (e.g. observation.images.wrist).
    :param tpv: lerobot: the third-person cameras' feature keys, comma-separated.
    :param out: the dataset to write (.h5).
    :param size: side of the square images (centre crop, then bicubic resize).
    :param test_fraction: share of trajectories kept for test, seeded by trajectory.
    :param seed: seed of the split.
    :param fps: frames per second recorded in the file.
    :param trim: cut every view of a trajectory to its shortest view instead of refusing it.
    :param overwrite: replace an existing tpil dataset at out.
    :param quiet: print no progress."""

    format: str
    src: str
    out: str
    fpv: str = ""
    tpv: tuple[str, ...] = ()
    size: int = 64
    test_fraction: float = 0.2
    seed: int = 0
    fps: float = 10.0
    trim: bool = False
    overwrite: bool = False
    quiet: bool = False

    def __post_init__(self) -> None:
        if self.format not in FORMATS:
            raise TpilError(f"format: must be one of {', '.join(FORMATS)}, got {self.format!r}")
        if self.size < 16:
            raise TpilError(f"--size must be at least 16 pixels, got {self.size}")
        if not 0.0 <= self.test_fraction < 1.0:
            raise TpilError(f"--test-fraction must be in [0, 1), got {self.test_fraction}")
        if self.seed < 0:
            raise TpilError(f"--seed must be 0 or more, got {self.seed}")
        if not self.fps > 0:
            raise TpilError(f"--fps must be a positive number, got {self.fps}")
        if self.format != "lerobot" and (self.fpv or self.tpv):
            raise TpilError(
                "--fpv and --tpv name a LeRobot dataset's cameras: use them with `tpil import lerobot`"
            )


def _read_image(path: Path) -> np.ndarray:
    import imageio.v3 as iio

    try:
        img = np.asarray(iio.imread(path))
    except Exception as e:  # imageio raises many types for a broken file
        raise TpilError(
            f"{path}: cannot read this image ({type(e).__name__}); replace or remove it"
        ) from None
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    return img


def _image_view(folder: Path, size: int) -> np.ndarray:
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_EXT)
    if not files:
        raise TpilError(f"{folder}: holds no .jpg or .png frames")
    frames = [_read_image(p) for p in files]
    shapes = {f.shape[:2] for f in frames}
    if len(shapes) > 1:
        raise TpilError(f"{folder}: its images have different sizes {sorted(shapes)}; one view has one size")
    return np.stack([square(f, size) for f in frames])


def _video_view(path: Path, size: int) -> np.ndarray:
    import imageio.v3 as iio

    try:
        frames = [np.asarray(f) for f in iio.imiter(path, plugin="FFMPEG")]
    except Exception as e:
        raise TpilError(
            f"{path}: cannot decode this video ({type(e).__name__}); re-encode it (e.g. H.264 mp4)"
        ) from None
    if not frames:
        raise TpilError(f"{path}: the video has no frames")
    return np.stack([square(f, size) for f in frames])


def read_trajectory(folder: Path, cfg: ImportConfig) -> tuple[np.ndarray, np.ndarray]:
    """(fpv (T, S, S, 3), tpv (V, T, S, S, 3)) of one trajectory folder."""
    if cfg.format == "ftpv":
        if not (folder / "fpv").is_dir():
            raise TpilError(f"{folder}: has no fpv folder (expected {folder}/fpv/000000.jpg ...)")
        views = (
            sorted(p for p in (folder / "tpv").glob("view_*") if p.is_dir())
            if (folder / "tpv").is_dir()
            else []
        )
        fpv = _image_view(folder / "fpv", cfg.size)
        tpv = [_image_view(v, cfg.size) for v in views]
        names = [v.name for v in views]
    else:
        if not (folder / "fpv.mp4").exists():
            raise TpilError(f"{folder}: has no fpv.mp4")
        vids = sorted(folder.glob("tpv_*.mp4"), key=lambda p: int(re.sub(r"\D", "", p.stem) or 0))
        fpv = _video_view(folder / "fpv.mp4", cfg.size)
        tpv = [_video_view(v, cfg.size) for v in vids]
        names = [v.name for v in vids]
    if not tpv:
        raise TpilError(f"{folder}: has no third-person view (tpv/view_0000/ or tpv_0.mp4)")
    counts = {"fpv": len(fpv), **{n: len(t) for n, t in zip(names, tpv, strict=True)}}
    if len(set(counts.values())) > 1:
        if not cfg.trim:
            raise TpilError(f"{folder}: its views have different frame counts {counts}; pass --trim to cut "
                            "every view to the shortest")  # fmt: skip
        n = min(counts.values())
        fpv, tpv = fpv[:n], [t[:n] for t in tpv]
    return fpv, np.stack(tpv)


def import_dataset(cfg: ImportConfig) -> dict[str, Any]:
    """Read every trajectory folder of ``cfg.src`` into ``cfg.out``; returns the dataset's summary."""
    src = Path(cfg.src)
    if not src.is_dir():
        raise TpilError(f"{src}: no such folder")
    folders = sorted(p for p in src.iterdir() if p.is_dir())
    if not folders:
        raise TpilError(
            f"{src}: holds no trajectory folders (one folder per trajectory, see docs/dataset.md)"
        )
    split = assign_split([f.name for f in folders], cfg.test_fraction, cfg.seed)
    config = {"import": cfg.format, "src": str(src.resolve()), "size": cfg.size, "trim": cfg.trim,
              "seed": cfg.seed, "test_fraction": cfg.test_fraction}  # fmt: skip
    n_views = None
    attrs = {"tpv_rig": "unknown", "split_seed": cfg.seed, "test_fraction": cfg.test_fraction}
    with DatasetWriter(cfg.out, IMPORT_ENV, cfg.size, cfg.fps, config, cfg.overwrite, attrs) as w:
        for folder in folders:
            fpv, tpv = read_trajectory(folder, cfg)
            n_views = tpv.shape[0] if n_views is None else n_views
            w.write_trajectory(folder.name, fpv, tpv, np.zeros((len(fpv), 0), np.float32), {},
                               {"split": split[folder.name], "source": str(folder)})  # fmt: skip
    with open_dataset(cfg.out) as ds:
        return ds.summary()


def export_ftpv(file: str, dest: str) -> int:
    """Write a dataset back into the ftpv folder layout (PNG frames, lossless); returns the frames written."""
    return export_folder(dest, lambda tmp: _write_ftpv(file, tmp))


def _write_ftpv(file: str, out: Path) -> int:
    import imageio.v3 as iio

    n = 0
    with open_dataset(file) as ds:
        for traj in ds:
            fpv, tpv = np.asarray(traj.fpv), np.asarray(traj.tpv)
            (out / traj.name / "fpv").mkdir(parents=True, exist_ok=True)
            for i, f in enumerate(fpv):
                iio.imwrite(out / traj.name / "fpv" / f"{i:06d}.png", f, plugin="pillow")
            for v in range(tpv.shape[0]):
                d = out / traj.name / "tpv" / f"view_{v:04d}"
                d.mkdir(parents=True, exist_ok=True)
                for i, f in enumerate(tpv[v]):
                    iio.imwrite(d / f"{i:06d}.png", f, plugin="pillow")
            n += fpv.shape[0] * (1 + tpv.shape[0])
    return n


@dataclass(frozen=True)
class ExportConfig:
    """``tpil export``. :param format: ftpv (PNG frames, lossless) or lerobot (a LeRobot v3.0 dataset, H.264).
    :param file: the dataset. :param dest: a new folder."""

    format: str
    file: str
    dest: str

    def __post_init__(self) -> None:
        if self.format not in ("ftpv", "lerobot"):
            raise TpilError(f"format: ftpv or lerobot can be exported, got {self.format!r}")


def run_import(cfg: ImportConfig) -> None:
    """``tpil import``: read the recordings, then print the dataset's summary."""
    if cfg.format == "lerobot":
        from tpil.data.lerobot import import_lerobot

        print(format_summary(import_lerobot(cfg)))
        return
    print(format_summary(import_dataset(cfg)))


def run_export(cfg: ExportConfig) -> None:
    if cfg.format == "lerobot":
        from tpil.data.lerobot_export import export_lerobot

        n = export_lerobot(cfg.file, cfg.dest)
        print(f"wrote {n} frames into {cfg.dest} (LeRobot v3.0)")
        return
    n = export_ftpv(cfg.file, cfg.dest)
    print(f"wrote {n} frames into {cfg.dest} (ftpv layout)")
