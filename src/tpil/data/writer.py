"""Writing a tpil multi-view dataset: the train/test split and :class:`DatasetWriter`.

Writing goes to a temporary file next to the target that is moved into place only when the writer closes
cleanly, so an interrupted run never leaves a file that looks complete. The target is claimed for the
writer's life (:class:`tpil.outputs.Claim`: a second writer of the same file is refused at once), and
without ``overwrite`` the move never replaces a file that appeared meanwhile (:func:`tpil.outputs.publish`).
Before each trajectory the free space and the file-size limit are checked against its uncompressed size,
and every write is flushed: a full disk is one :class:`~tpil.errors.TpilError`, with the temporary file
removed.
"""

from __future__ import annotations

import errno
import json
import os
import resource
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import h5py
import numpy as np

from tpil import errors
from tpil._version import __version__
from tpil.data.layout import COMPRESSIONS, FORMAT, FORMAT_VERSION, SPLITS
from tpil.errors import TpilError
from tpil.outputs import Claim, disk_error, publish, stale_temps

SLACK = 1 << 20  # bytes of metadata allowed for beyond a trajectory's arrays
# HDF5 objects of a file whose write failed: HDF5 crashes (SIGSEGV) when they are closed, so they are kept
# alive until the process ends, which the CLI then does with os._exit (tpil.cli.entry)
_GRAVEYARD: list[Any] = []


def _disk_free(folder: Path) -> int:
    """Bytes free to an unprivileged writer in ``folder``'s file system."""
    st = os.statvfs(folder)
    return int(st.f_bavail * st.f_frsize)


def _as_os_error(e: BaseException) -> OSError:
    """HDF5 reports a failed write as a RuntimeError whose text holds the errno; the OSError it means."""
    if isinstance(e, OSError) and e.errno:
        return e
    text = str(e)
    for code in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EROFS):
        if f"errno = {code}," in text:
            return OSError(code, os.strerror(code))
    return OSError(errno.EIO, text.split("(")[0].strip() or "write failed")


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

        self.overwrite = overwrite
        self.tmp = self.path.with_name(f"{self.path.name}.tmp-{os.getpid()}")
        self.claim = Claim(self.path).acquire()
        try:
            remove_stale_temps(self.path)
            self.file = h5py.File(self.tmp, "w")
            self._closed = False
        except OSError as e:
            self.claim.release()
            reason = getattr(e, "strerror", None) or str(e).split("(")[0].strip()
            raise TpilError(f"--out: cannot write {self.path} ({reason}); choose a writable folder") from None
        except BaseException:  # SIGTERM or Ctrl-C while h5py was creating the file: it may exist already
            self.tmp.unlink(missing_ok=True)
            self.claim.release()
            raise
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
        arrays = [fpv, tpv, actions, *(np.asarray(a) for a in states.values())]
        self._check_room(sum(int(np.asarray(a).nbytes) for a in arrays) + SLACK)
        made: list[Any] = []
        try:
            g = self.group.create_group(name)
            made.append(g)
            h, w = fpv.shape[1:3]
            c, z = min(T, self.chunk_frames), self.compression
            made += [g.create_dataset("fpv", data=fpv.astype(np.uint8), chunks=(c, h, w, 3), compression=z),
                    g.create_dataset("tpv", data=tpv.astype(np.uint8), chunks=(1, c, h, w, 3), compression=z),
                    g.create_dataset("actions", data=actions)]  # fmt: skip
            sg = g.create_group("state")
            made.append(sg)
            made += [sg.create_dataset(key, data=np.asarray(arr)) for key, arr in states.items()]
            for k, v in attrs.items():
                g.attrs[k] = _attr_value(v)
            for d in (m for m in made if isinstance(m, h5py.Dataset)):  # a failed write raises here
                d.flush()
            self.file.flush()
        except (OSError, RuntimeError) as e:
            errors.HDF5_WRITE_FAILED = True
            _GRAVEYARD.extend(made)  # never closed: closing what HDF5 failed to write crashes it
            raise disk_error(_as_os_error(e), self.path) from None

    def _check_room(self, need: int) -> None:
        """Refuse, before writing, a trajectory that could not fit: ``need`` bytes (its arrays
        uncompressed, and some metadata) against the free space and the file-size limit (``ulimit -f``)."""
        free = _disk_free(self.tmp.parent)
        size = self.tmp.stat().st_size if self.tmp.exists() else 0
        limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
        if limit != resource.RLIM_INFINITY and size + need > limit:
            raise disk_error(OSError(errno.EFBIG, "File too large"), self.path)
        if free < need:
            raise disk_error(OSError(errno.ENOSPC, "No space left on device"), self.path)

    def close(self) -> Path:
        """Finish the file and move it into place (:func:`~tpil.outputs.publish`). Returns the final path."""
        if not self._closed:
            try:
                self.file.attrs["num_trajectories"] = len(self.group)
                self.file.close()
            except (OSError, RuntimeError) as e:
                errors.HDF5_WRITE_FAILED = True
                self.abort()
                raise disk_error(_as_os_error(e), self.path) from None
            self._closed = True
            try:
                publish(self.tmp, self.path, self.overwrite)
            except OSError as e:
                raise disk_error(e, self.path) from None
            finally:
                self.tmp.unlink(missing_ok=True)
                self.claim.release()
        return self.path

    def abort(self) -> None:
        """Drop the temporary file; the target is left as it was."""
        if not self._closed:
            try:
                if errors.HDF5_WRITE_FAILED:
                    _GRAVEYARD.append(self.file)  # its descriptor stays open until the process ends
                else:
                    self.file.close()
            except (OSError, RuntimeError):
                errors.HDF5_WRITE_FAILED = True
                _GRAVEYARD.append(self.file)
            finally:
                self.tmp.unlink(missing_ok=True)
                self.claim.release()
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
