"""Writing a tpil multi-view dataset: the train/test split and :class:`DatasetWriter`.

Writing goes to a temporary file next to the target that is renamed only when the writer closes cleanly,
so an interrupted run never leaves a file that looks complete.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import h5py
import numpy as np

from tpil._version import __version__
from tpil.data.layout import COMPRESSIONS, FORMAT, FORMAT_VERSION, SPLITS
from tpil.errors import TpilError
from tpil.outputs import stale_temps


def assign_split(names: list[str], test_fraction: float = 0.2, seed: int = 0) -> dict[str, str]:
    """A fixed, seeded split by trajectory: ``round(test_fraction * n)`` test trajectories (at least one
    when there are two or more), the rest train. The same names and seed give the same split."""
    n = len(names)
    n_test = int(round(test_fraction * n))
    if n >= 2:
        n_test = min(max(n_test, 1), n - 1)
    else:
        n_test = 0
    order = np.random.default_rng(seed).permutation(n)
    test = {names[i] for i in order[:n_test]}
    return {name: ("test" if name in test else "train") for name in names}


def _attr_value(value: Any) -> Any:
    if isinstance(value, dict | list | tuple) and not isinstance(value, np.ndarray):
        if isinstance(value, dict) or any(isinstance(v, dict | str) for v in value):
            return json.dumps(value)
    return value


def _is_tpil_dataset(path: Path) -> bool:
    try:
        with h5py.File(path, "r") as f:
            return bool(f.attrs.get("format") == FORMAT)
    except OSError:
        return False


def remove_stale_temps(path: Path) -> list[Path]:
    """Delete ``path.tmp-<pid>`` files left by writers that were killed (their pid is gone): a kill -9
    cannot clean up after itself, the next write to the same path does."""
    removed = stale_temps(path.parent, f"{path.name}.tmp-*")
    for tmp in removed:
        tmp.unlink(missing_ok=True)
    return removed


class DatasetWriter:
    """Writes trajectories into ``path`` via ``path + '.tmp-<pid>'``; renamed on a clean ``close``.

    :param path: the final file.
    :param env_id: the Gymnasium id the data came from (or ``"import"``).
    :param image_size: side of the square images.
    :param fps: frames per second of the recordings.
    :param config: JSON-serialisable description of how the data was made.
    :param overwrite: replace an existing ``path``; otherwise an existing file is refused.
    :param compression: ``lzf`` (fast, the default), ``gzip`` (smaller, slower) or ``none``.
    :param chunk_frames: frames per HDF5 chunk of each view (16; 1 makes random reads of single frames
        cheapest, for streaming large datasets).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        env_id: str,
        image_size: int,
        fps: float,
        config: Mapping[str, Any],
        overwrite: bool = False,
        attrs: Mapping[str, Any] | None = None,
        compression: str = "lzf",
        chunk_frames: int = 16,
    ) -> None:
        if compression not in COMPRESSIONS:
            raise TpilError(f"--compression must be one of {', '.join(COMPRESSIONS)}, got {compression!r}")
        if chunk_frames < 1:
            raise TpilError(f"--chunk-frames must be at least 1, got {chunk_frames}")
        self.compression = None if compression == "none" else compression
        self.chunk_frames = int(chunk_frames)
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise TpilError(f"--out: {self.path} already exists; pass --overwrite to replace it")
        if self.path.is_dir():
            raise TpilError(f"--out: {self.path} is a directory; give a file name such as data/x.h5")
        if self.path.exists() and not _is_tpil_dataset(self.path):
            raise TpilError(
                f"--out: {self.path} is not a tpil dataset; --overwrite only replaces tpil's own files: "
                "remove it yourself or pick another name"
            )

        self.tmp = self.path.with_name(f"{self.path.name}.tmp-{os.getpid()}")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            remove_stale_temps(self.path)
            self.file = h5py.File(self.tmp, "w")
        except OSError as e:
            reason = getattr(e, "strerror", None) or str(e).split("(")[0].strip()
            raise TpilError(f"--out: cannot write {self.path} ({reason}); choose a writable folder") from None
        self._closed = False
        try:  # an interrupt before the caller's ``with`` took over must not leave the temporary file
            root = self.file.attrs
            root["format"] = FORMAT
            root["format_version"] = FORMAT_VERSION
            root["env_id"] = env_id
            root["image_size"] = int(image_size)
            root["fps"] = float(fps)
            root["config"] = json.dumps(dict(config))
            root["created_by"] = f"tpil {__version__}"
            for k, v in (attrs or {}).items():
                root[k] = _attr_value(v)
            self.group = self.file.create_group("trajectories")
        except BaseException:
            self.abort()
            raise

    def write_trajectory(
        self,
        name: str,
        fpv: np.ndarray,
        tpv: np.ndarray,
        actions: np.ndarray,
        states: Mapping[str, np.ndarray],
        attrs: Mapping[str, Any],
    ) -> None:
        """Store one trajectory.

        :param fpv: (T, H, W, 3) uint8.
        :param tpv: (V, T, H, W, 3) uint8, synchronized with ``fpv``.
        :param actions: (T, A) float32 or (T,) int64; ``actions[t]`` was taken after frame ``t``.
        :param states: per-step arrays with a leading T axis.
        :param attrs: scalars/JSON-able attributes; must include ``split`` ("train" or "test").
        """
        T = fpv.shape[0]
        if fpv.ndim != 4 or fpv.shape[-1] != 3 or tpv.ndim != 5 or tpv.shape[1] != T or actions.shape[0] != T:
            raise ValueError(
                f"inconsistent shapes: fpv {fpv.shape}, tpv {tpv.shape}, actions {actions.shape}"
            )
        if attrs.get("split") not in SPLITS:
            raise ValueError("attrs['split'] must be 'train' or 'test'")
        g = self.group.create_group(name)
        h, w = fpv.shape[1:3]
        c, z = min(T, self.chunk_frames), self.compression
        g.create_dataset("fpv", data=fpv.astype(np.uint8), chunks=(c, h, w, 3), compression=z)
        g.create_dataset("tpv", data=tpv.astype(np.uint8), chunks=(1, c, h, w, 3), compression=z)
        g.create_dataset("actions", data=actions)
        sg = g.create_group("state")
        for key, arr in states.items():
            sg.create_dataset(key, data=np.asarray(arr))
        for k, v in attrs.items():
            g.attrs[k] = _attr_value(v)

    def close(self) -> Path:
        """Finish the file and move it into place. Returns the final path."""
        if not self._closed:
            self.file.attrs["num_trajectories"] = len(self.group)
            self.file.close()
            os.replace(self.tmp, self.path)
            self._closed = True
        return self.path

    def abort(self) -> None:
        """Drop the temporary file; the target is left as it was."""
        if not self._closed:
            try:
                self.file.close()
            finally:
                self.tmp.unlink(missing_ok=True)
                self._closed = True

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
