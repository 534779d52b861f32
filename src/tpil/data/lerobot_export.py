"""``tpil export lerobot``: a tpil dataset as a LeRobot v3.0 dataset, written with ``pyarrow`` and PyAV.

One parquet file of rows and one mp4 per camera hold every episode (``meta/episodes`` gives each one's rows
and its span in the videos); the mp4s are lossless H.264 (yuv444p, CRF 0: the colour conversion moves a
pixel by at most 2 levels); ``meta/stats.json`` has the statistics LeRobot's loader normalises with, and
``meta/tasks.parquet`` is laid out as LeRobot's pandas reads it. tpil's own metadata (env id, rig,
trajectory names and splits) goes under ``info.json``'s ``tpil`` key, which :mod:`tpil.data.lerobot`
reads back. The FPV camera is ``observation.images.fpv``, the rig's TPV cameras
``observation.images.tpv_0``, ``observation.images.tpv_1``, ...
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from tpil.data.dataset import open_dataset
from tpil.outputs import export_folder

FPV_KEY = "observation.images.fpv"
CHUNKS_SIZE = 1000
INDEX_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")


def _encode(path: Path, frames: list[np.ndarray], fps: float) -> list[float]:
    """Write frames (each (T, S, S, 3)) one episode after another into one H.264 mp4; returns each
    episode's start time in seconds."""
    from fractions import Fraction

    import av

    path.parent.mkdir(parents=True, exist_ok=True)
    starts, t = [], 0
    rate = Fraction(fps).limit_denominator(1000)
    with av.open(str(path), "w") as out:
        s = out.add_stream("libx264", rate=rate)
        s.width, s.height = frames[0].shape[2], frames[0].shape[1]
        s.pix_fmt = "yuv444p"
        s.options = {"crf": "0", "g": "2", "preset": "medium"}
        for ep in frames:
            starts.append(t / fps)
            for f in ep:
                vf = av.VideoFrame.from_ndarray(np.ascontiguousarray(f), format="rgb24")
                vf.pts = t
                vf.time_base = 1 / rate
                for packet in s.encode(vf):
                    out.mux(packet)
                t += 1
        for packet in s.encode():
            out.mux(packet)
    return starts


def _stats(x: np.ndarray, image: bool = False) -> dict[str, Any]:
    """LeRobot's per-feature statistics: min, max, mean, std (per channel, shape (3, 1, 1), in [0, 1] for
    a camera) and count."""
    if image:
        v = x.reshape(-1, 3).astype(np.float64) / 255.0
        f = lambda a: np.asarray(a).reshape(3, 1, 1).tolist()  # noqa: E731
        return {
            "min": f(v.min(0)),
            "max": f(v.max(0)),
            "mean": f(v.mean(0)),
            "std": f(v.std(0)),
            "count": [int(x.shape[0])],
        }
    v = x.reshape(len(x), -1).astype(np.float64)
    return {
        "min": v.min(0).tolist(),
        "max": v.max(0).tolist(),
        "mean": v.mean(0).tolist(),
        "std": v.std(0).tolist(),
        "count": [len(x)],
    }


def export_lerobot(file: str, dest: str) -> int:
    """A tpil dataset as a LeRobot v3.0 dataset in the new folder ``dest``; returns the frames written."""
    return export_folder(dest, lambda tmp: _write_v30(file, tmp))


class _Episodes:
    """Every trajectory of a dataset gathered as LeRobot's rows, videos and episode records."""

    def __init__(self, ds: Any) -> None:
        trajs = list(ds)
        self.fps = float(ds.attrs.get("fps", 10.0))
        self.task = str(ds.env_id)
        self.keys = [FPV_KEY] + [f"observation.images.tpv_{v}" for v in range(trajs[0].num_views)]
        self.videos: dict[str, list[np.ndarray]] = {k: [] for k in self.keys}
        self.rows: dict[str, list[Any]] = {c: [] for c in ("action", *INDEX_COLUMNS)}
        self.eps: list[dict[str, Any]] = []
        self.meta: dict[str, Any] = {}
        self.actions: list[np.ndarray] = []
        for t in trajs:
            self._add(t)

    @property
    def frames(self) -> int:
        return len(self.rows["index"])

    def _add(self, t: Any) -> None:
        e, index = len(self.eps), self.frames
        fpv, tpv, act = np.asarray(t.fpv), np.asarray(t.tpv), np.asarray(t.actions)
        n = len(fpv)
        for k, frames in zip(self.keys, [fpv, *tpv], strict=True):
            self.videos[k].append(frames)
        discrete = act.ndim == 1 and np.issubdtype(act.dtype, np.integer)
        act = act.astype(np.int64) if discrete else act.reshape(n, -1).astype(np.float32)
        self.actions.append(act)
        self.rows["action"] += act.tolist()
        self.rows["timestamp"] += (np.arange(n) / self.fps).astype(np.float32).tolist()
        self.rows["frame_index"] += list(range(n))
        self.rows["episode_index"] += [e] * n
        self.rows["index"] += list(range(index, index + n))
        self.rows["task_index"] += [0] * n
        self.eps.append(
            {
                "episode_index": e,
                "tasks": [self.task],
                "length": n,
                "data/chunk_index": 0,
                "data/file_index": 0,
                "dataset_from_index": index,
                "dataset_to_index": index + n,
            }
        )
        attrs = t.attrs
        self.meta[str(e)] = {
            "name": t.name,
            "split": t.split,
            **{k: _jsonable(attrs[k]) for k in ("seed", "success") if k in attrs},
        }


def _features(keys: list[str], size: int, fps: float, action_dim: int, discrete: bool) -> dict[str, Any]:
    video_info = {
        "video.height": size,
        "video.width": size,
        "video.codec": "h264",
        "video.pix_fmt": "yuv444p",
        "video.is_depth_map": False,
        "video.fps": fps,
        "video.channels": 3,
        "has_audio": False,
    }
    feat: dict[str, dict[str, Any]] = {
        k: {
            "dtype": "video",
            "shape": [size, size, 3],
            "names": ["height", "width", "channels"],
            "info": video_info,
        }
        for k in keys
    }
    feat["action"] = {"dtype": "int64" if discrete else "float32", "shape": [action_dim], "names": None}
    feat["timestamp"] = {"dtype": "float32", "shape": [1], "names": None}
    for c in INDEX_COLUMNS[1:]:
        feat[c] = {"dtype": "int64", "shape": [1], "names": None}
    return feat


def _write_v30(file: str, root: Path) -> int:
    import pyarrow as pa
    import pyarrow.parquet as pq

    with open_dataset(file) as ds:
        g = _Episodes(ds)
        env_id, rig, size = str(ds.env_id), str(ds.attrs.get("tpv_rig", "unknown")), ds.image_size
    fps = g.fps
    starts = {
        k: _encode(root / "videos" / k / "chunk-000" / "file-000.mp4", frames, fps)
        for k, frames in g.videos.items()
    }
    for e, ep in enumerate(g.eps):
        for k in g.keys:
            ep |= {
                f"videos/{k}/chunk_index": 0,
                f"videos/{k}/file_index": 0,
                f"videos/{k}/from_timestamp": starts[k][e],
                f"videos/{k}/to_timestamp": starts[k][e] + ep["length"] / fps,
            }
    discrete = g.actions[0].ndim == 1
    A = 1 if discrete else g.actions[0].shape[1]
    (root / "data" / "chunk-000").mkdir(parents=True, exist_ok=True)
    schema = pa.schema(
        [("action", pa.int64() if discrete else pa.list_(pa.float32(), A)), ("timestamp", pa.float32())]
        + [(c, pa.int64()) for c in INDEX_COLUMNS[1:]]
    )
    pq.write_table(pa.table(g.rows, schema=schema), root / "data" / "chunk-000" / "file-000.parquet")
    (root / "meta" / "episodes" / "chunk-000").mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(g.eps), root / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    _write_tasks(root / "meta" / "tasks.parquet", [g.task])
    info = {
        "codebase_version": "v3.0",
        "robot_type": env_id,
        "total_episodes": len(g.eps),
        "total_frames": g.frames,
        "total_tasks": 1,
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 500,
        "fps": fps,
        "splits": {"train": f"0:{len(g.eps)}"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": _features(g.keys, size, fps, A, discrete),
        "tpil": {"env_id": env_id, "rig": rig, "fpv": FPV_KEY, "tpv": g.keys[1:], "episodes": g.meta},
    }
    stats = {k: _stats(np.concatenate(g.videos[k]), image=True) for k in g.keys}
    stats["action"] = _stats(np.concatenate(g.actions))
    stats |= {c: _stats(np.asarray(g.rows[c], dtype=np.float64)) for c in INDEX_COLUMNS}
    (root / "meta" / "info.json").write_text(json.dumps(info, indent=2))
    (root / "meta" / "stats.json").write_text(json.dumps(stats))
    return g.frames * len(g.keys)


def _jsonable(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


def _write_tasks(path: Path, tasks: list[str]) -> None:
    """``meta/tasks.parquet`` as LeRobot's pandas writes it: the task string is the (named) index."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": "task",
                "field_name": "task",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
    }
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), "task": pa.array(tasks)})
    table = table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})
    pq.write_table(table, path)
