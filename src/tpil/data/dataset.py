"""The tpil multi-view dataset: one self-describing HDF5 file, no pickles (layout in ``docs/dataset.md``).
Reading it (:func:`open_dataset`, :class:`Dataset`, :class:`Trajectory`) and checking its layout; writing
is :mod:`tpil.data.writer`'s."""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from tpil.data.layout import COMPRESSIONS, FORMAT, FORMAT_VERSION, SPLITS
from tpil.data.writer import DatasetWriter, assign_split, remove_stale_temps
from tpil.errors import DatasetError

__all__ = [
    "COMPRESSIONS",
    "FORMAT",
    "FORMAT_VERSION",
    "SPLITS",
    "Dataset",
    "DatasetWriter",
    "Trajectory",
    "assign_split",
    "check_layout",
    "open_dataset",
    "remove_stale_temps",
]  # the writer's, re-exported


@dataclass(frozen=True)
class Trajectory:
    """One trajectory of an open dataset; arrays are read lazily from the file."""

    name: str
    group: h5py.Group

    @property
    def fpv(self) -> h5py.Dataset:
        """(T, H, W, 3) uint8."""
        return self.group["fpv"]

    @property
    def tpv(self) -> h5py.Dataset:
        """(V, T, H, W, 3) uint8."""
        return self.group["tpv"]

    @property
    def actions(self) -> np.ndarray:
        return np.asarray(self.group["actions"])

    @property
    def split(self) -> str:
        return str(self.group.attrs["split"])

    @property
    def success(self) -> bool:
        return bool(self.group.attrs.get("success", False))

    @property
    def length(self) -> int:
        return int(self.group["fpv"].shape[0])

    @property
    def num_views(self) -> int:
        return int(self.group["tpv"].shape[0])

    def state(self, key: str) -> np.ndarray:
        if key not in self.group["state"]:
            raise DatasetError(
                f"{self.group.file.filename}: trajectory {self.name} has no state field {key!r}"
            )
        return np.asarray(self.group["state"][key])

    @property
    def attrs(self) -> dict[str, Any]:
        return dict(self.group.attrs)


class Dataset:
    """Read-only view of a tpil HDF5 dataset. Use :func:`open_dataset`; close it (or use ``with``)."""

    def __init__(self, path: Path, file: h5py.File) -> None:
        self.path = path
        self.file = file
        self.attrs: dict[str, Any] = dict(file.attrs)
        self.names: list[str] = sorted(file["trajectories"].keys())

    @property
    def env_id(self) -> str:
        return str(self.attrs["env_id"])

    @property
    def image_size(self) -> int:
        return int(self.attrs["image_size"])

    @property
    def config(self) -> dict[str, Any]:
        return dict(json.loads(self.attrs.get("config", "{}")))

    def __len__(self) -> int:
        return len(self.names)

    def __iter__(self) -> Iterator[Trajectory]:
        return (self[n] for n in self.names)

    def __getitem__(self, name: str) -> Trajectory:
        if name not in self.file["trajectories"]:
            raise DatasetError(
                f"{self.path}: no trajectory named {name!r}; it has {', '.join(self.names[:5])}"
                + (" ..." if len(self.names) > 5 else "")
            )
        return Trajectory(name, self.file["trajectories"][name])

    def split_names(self, split: str) -> list[str]:
        if split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}")
        return [n for n in self.names if self[n].split == split]

    def summary(self) -> dict[str, Any]:
        trajs = list(self)
        views = sorted({t.num_views for t in trajs})
        frames = sum(t.length for t in trajs)
        return {
            "path": str(self.path),
            "env_id": self.env_id,
            "trajectories": len(trajs),
            "views": {"fpv": 1, "tpv": views[0] if len(views) == 1 else views},
            "frames_per_view": frames,
            "frames_total": sum(t.length * (1 + t.num_views) for t in trajs),
            "trajectory_length": {
                "min": min((t.length for t in trajs), default=0),
                "max": max((t.length for t in trajs), default=0),
            },
            "split": {s: len(self.split_names(s)) for s in SPLITS},
            "success_rate": float(np.mean([t.success for t in trajs])) if trajs else 0.0,
            "image_size": self.image_size,
            "fps": float(self.attrs.get("fps", 0.0)),
            "created_by": str(self.attrs.get("created_by", "")),
        }

    def close(self) -> None:
        self.file.close()

    def __enter__(self) -> Dataset:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_dataset(path: str | os.PathLike[str]) -> Dataset:
    """Open a tpil dataset read-only, checking that it is one.

    :raises DatasetError: the file is missing, not HDF5, or not in the tpil layout (the message says which).
    """
    p = Path(path)
    if not p.exists():
        raise DatasetError(f"{p}: no such file; create one with `tpil collect` or `tpil import`")
    if p.is_dir():
        raise DatasetError(f"{p}: is a directory, not a tpil dataset (.h5 file)")
    try:
        f = h5py.File(p, "r")
    except OSError as e:
        raise DatasetError(_unreadable(p, e)) from None
    fmt = f.attrs.get("format")
    if fmt != FORMAT:
        f.close()
        raise DatasetError(f"{p}: not a tpil dataset (attribute format={fmt!r}, expected {FORMAT!r})")
    if "trajectories" not in f:
        f.close()
        raise DatasetError(f"{p}: has the tpil format attribute but no trajectories group; it is damaged or "
                           "was not finished: collect or import it again")  # fmt: skip
    version = int(f.attrs.get("format_version", 0))
    if version > FORMAT_VERSION:
        f.close()
        raise DatasetError(f"{p}: format_version {version} is newer than this tpil reads ({FORMAT_VERSION})")
    try:
        check_layout(p, f)
    except DatasetError:
        f.close()
        raise
    return Dataset(p, f)


def _unreadable(p: Path, e: OSError) -> str:
    """Why h5py could not open ``p``, in words that point at the fix (an empty or cut-short file is not
    "not HDF5": it was not finished)."""
    size = p.stat().st_size
    if size == 0:
        return f"{p}: is empty (0 bytes); it was never written: collect or import it again"
    if "truncated file" in str(e):
        return (f"{p}: is a truncated HDF5 file ({size} bytes, fewer than its header records); it was cut "
                "short while copying or writing: copy, collect or import it again")  # fmt: skip
    return f"{p}: not an HDF5 file; give a dataset written by `tpil collect`"


def _check_actions(where: str, g: h5py.Group, steps: int) -> None:
    """``actions``: one row per frame, numbers, all finite (a NaN would pass silently into training)."""
    if "actions" not in g:
        raise DatasetError(f"{where} has no 'actions' array")
    act = g["actions"]
    if not act.shape or act.shape[0] != steps:
        raise DatasetError(f"{where}: actions has shape {act.shape}, expected {steps} rows like its fpv")
    if not np.issubdtype(act.dtype, np.number):
        raise DatasetError(f"{where}: actions is {act.dtype}, expected numbers")
    if np.issubdtype(act.dtype, np.floating) and not np.isfinite(act[()]).all():
        raise DatasetError(f"{where}: actions holds NaN or infinite values")


def check_layout(path: Path, f: h5py.File) -> None:
    """The structure every reader relies on, checked from metadata only (no frame is read): the root's
    ``env_id`` and integer ``image_size``, and per trajectory uint8 ``fpv`` (T, S, S, 3) and ``tpv``
    (V, T, S, S, 3) of the same T and S, finite numeric ``actions`` with T rows, and a ``split``. The message
    names the trajectory and field. Only the small ``actions`` arrays are read, never a frame."""
    env = f.attrs.get("env_id")
    if not isinstance(env, str | bytes):
        raise DatasetError(
            f"{path}: root attribute env_id is missing or not a string; re-collect or re-import"
        )
    size = f.attrs.get("image_size")
    if isinstance(size, str | bytes) or not np.issubdtype(np.asarray(size).dtype, np.integer):
        raise DatasetError(f"{path}: root attribute image_size must be an integer, got {size!r}")
    s = int(size)
    for name, g in f["trajectories"].items():
        where = f"{path}: trajectory {name}"
        for key in ("fpv", "tpv"):
            if key not in g:
                raise DatasetError(f"{where} has no {key!r} array")
            if g[key].dtype != np.uint8:
                raise DatasetError(f"{where}: {key} is {g[key].dtype}, expected uint8 images")
        fpv, tpv = g["fpv"].shape, g["tpv"].shape
        if len(fpv) != 4 or fpv[1:] != (s, s, 3):
            raise DatasetError(f"{where}: fpv has shape {fpv}, expected (T, {s}, {s}, 3)")
        if len(tpv) != 5 or tpv[1] != fpv[0] or tpv[2:] != (s, s, 3):
            raise DatasetError(
                f"{where}: tpv has shape {tpv}, expected (V, {fpv[0]}, {s}, {s}, 3) like its fpv"
            )
        _check_actions(where, g, fpv[0])
        if g.attrs.get("split") not in SPLITS:
            raise DatasetError(
                f"{where}: attribute split is {g.attrs.get('split')!r}, expected train or test"
            )
