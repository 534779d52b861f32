"""LeRobot datasets in and out, read and written directly: ``pyarrow`` for the parquet and meta files, PyAV
(``av``, which bundles FFmpeg) for the mp4s. The ``lerobot`` package itself caps torch below ours and
cannot decode its own videos without a system FFmpeg.

Two layouts are read:

- **v2.x** (v2.0, v2.1): one parquet file and one mp4 per camera per episode, at the paths ``info.json``'s
  ``data_path`` and ``video_path`` give (``episode_chunk``, ``episode_index``, ``video_key``);
  ``meta/episodes.jsonl`` lists the episodes and their tasks; ``meta/tasks.jsonl`` the task strings.
- **v3.0**: several episodes per file; ``meta/episodes/**/*.parquet`` gives each episode's data file
  (``data/chunk_index``, ``data/file_index``), its rows and, per camera, its video file and the
  ``from_timestamp`` / ``to_timestamp`` of its frames there; ``meta/tasks.parquet`` the task strings.

A camera is a feature of ``info.json`` whose dtype is ``video`` (an mp4) or ``image`` (PNG or JPEG bytes in
the parquet). Each episode becomes a trajectory: its ``--fpv`` camera's frames, its ``--tpv`` cameras' as
the views, ``action`` and ``observation.state`` where present. Episodes stream one at a time, so a dataset
larger than memory imports. ``tpil export lerobot`` writes v3.0: lossless H.264 mp4s (yuv444p, CRF 0; the
colour conversion alone moves a pixel by at most 2 levels, under 1 on average), the statistics LeRobot's
loader reads, and tpil's own metadata (env id, trajectory names, splits) under ``info.json``'s ``tpil``
key, so an exported tpil dataset imports back as it was, its env included.
"""

from __future__ import annotations

import io
import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from tpil.data.dataset import DatasetWriter, assign_split, open_dataset
from tpil.errors import TpilError
from tpil.outputs import Claim, disk_error, publish

CAMERA_DTYPES = ("video", "image")
FPV_KEY = "observation.images.fpv"
CHUNKS_SIZE = 1000


def _fail(path: Path, what: str) -> TpilError:
    return TpilError(f"{path}: {what}")


def read_info(root: Path) -> dict[str, Any]:
    """``meta/info.json``, checked: a dict with a supported ``codebase_version`` and ``features``."""
    path = root / "meta" / "info.json"
    try:
        info = json.loads(path.read_text())
    except FileNotFoundError:
        raise _fail(
            path, "missing; a LeRobot dataset has meta/info.json (is DIR the dataset's root?)"
        ) from None
    except (OSError, ValueError) as e:
        raise _fail(path, f"unreadable ({type(e).__name__}); restore it from the dataset's source") from None
    if not isinstance(info, dict) or not isinstance(info.get("features"), dict):
        raise _fail(path, "has no features mapping; it is not a LeRobot info.json")
    version = str(info.get("codebase_version", ""))
    if not (version.startswith("v2.") or version == "v3.0"):
        raise _fail(
            path, f"codebase_version {version or '(none)'} is not supported; tpil reads v2.x and v3.0"
        )
    return info


def cameras(info: dict[str, Any]) -> list[str]:
    return [k for k, f in info["features"].items() if isinstance(f, dict) and f.get("dtype") in CAMERA_DTYPES]


def _check_keys(root: Path, info: dict[str, Any], keys: list[str], flag: str) -> None:
    known = cameras(info)
    for k in keys:
        if k not in known:
            raise TpilError(f"{flag}: {k!r} is not a camera of {root / 'meta' / 'info.json'}; its cameras "
                            f"are {', '.join(known) or '(none)'}")  # fmt: skip


def _read_parquet(path: Path, columns: list[str] | None = None) -> Any:
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except FileNotFoundError:
        raise _fail(path, "missing; the dataset is incomplete") from None
    except (OSError, pa.ArrowException) as e:
        raise _fail(path, f"unreadable parquet ({type(e).__name__}); restore it") from None
    for c in columns or []:
        if c not in table.column_names:
            raise _fail(path, f"has no column {c!r} (it has {', '.join(table.column_names)})")
    return table


def _jsonl(path: Path) -> list[dict[str, Any]]:
    try:
        return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    except FileNotFoundError:
        raise _fail(path, "missing; a v2.x dataset lists its episodes there") from None
    except (OSError, ValueError) as e:
        raise _fail(path, f"unreadable ({type(e).__name__})") from None


def episodes(root: Path, info: dict[str, Any], keys: list[str]) -> list[dict[str, Any]]:
    """Per episode: ``index``, ``tasks``, the parquet ``data`` file, the rows ``rows`` (v3.0: the
    ``index`` range; v2.x: None, the whole file) and per camera ``(video file, from_timestamp)``."""
    version = str(info["codebase_version"])
    out = []
    if version.startswith("v2."):
        chunk = int(info.get("chunks_size", CHUNKS_SIZE))
        for e in sorted(_jsonl(root / "meta" / "episodes.jsonl"), key=lambda e: int(e["episode_index"])):
            i = int(e["episode_index"])
            data = root / info["data_path"].format(episode_chunk=i // chunk, episode_index=i)
            videos = {k: (root / info["video_path"].format(episode_chunk=i // chunk, video_key=k,
                                                            episode_index=i), 0.0)
                      for k in keys if info["features"][k]["dtype"] == "video"}  # fmt: skip
            out.append({"index": i, "tasks": list(e.get("tasks", [])), "data": data, "rows": None,
                        "videos": videos})  # fmt: skip
        return out
    files = sorted((root / "meta" / "episodes").glob("**/*.parquet"))
    if not files:
        raise _fail(
            root / "meta" / "episodes", "holds no parquet files; a v3.0 dataset lists its episodes there"
        )
    for f in files:
        need = [
            "episode_index",
            "data/chunk_index",
            "data/file_index",
            "dataset_from_index",
            "dataset_to_index",
        ]
        for k in keys:
            if info["features"][k]["dtype"] == "video":
                need += [f"videos/{k}/chunk_index", f"videos/{k}/file_index", f"videos/{k}/from_timestamp"]
        rows = _read_parquet(f, need).to_pylist()
        for r in rows:
            data = root / info["data_path"].format(
                chunk_index=r["data/chunk_index"], file_index=r["data/file_index"]
            )
            videos = {}
            for k in keys:
                if info["features"][k]["dtype"] == "video":
                    where = info["video_path"].format(video_key=k, chunk_index=r[f"videos/{k}/chunk_index"],
                                                      file_index=r[f"videos/{k}/file_index"])  # fmt: skip
                    videos[k] = (root / where, float(r[f"videos/{k}/from_timestamp"]))
            span = (int(r["dataset_from_index"]), int(r["dataset_to_index"]))
            out.append({"index": int(r["episode_index"]), "tasks": list(r.get("tasks") or []), "data": data,
                        "rows": span, "videos": videos})  # fmt: skip
    return sorted(out, key=lambda e: e["index"])


def _episode_rows(ep: dict[str, Any], keys: list[str], info: dict[str, Any]) -> dict[str, Any]:
    """The episode's rows of its parquet file: ``timestamp`` and, where present, ``action``,
    ``observation.state`` and the image cameras' bytes."""
    import pyarrow.compute as pc

    need = ["timestamp"] + (["episode_index"] if ep["rows"] is not None else [])
    need += [k for k in keys if info["features"][k]["dtype"] == "image"]
    table = _read_parquet(ep["data"], need)
    if ep["rows"] is not None:
        table = table.filter(pc.equal(table["episode_index"], ep["index"]))
    cols: dict[str, Any] = {"timestamp": np.asarray(table["timestamp"].to_pylist(), dtype=np.float64)}
    import pyarrow as pa

    for name in ("action", "observation.state"):
        if name in table.column_names:
            integer = pa.types.is_integer(table.schema.field(name).type)  # discrete actions stay (T,) int64
            cols[name] = np.asarray(table[name].to_pylist(), dtype=np.int64 if integer else np.float32)
    for k in need[1:]:
        if k != "episode_index":
            cols[k] = table[k].to_pylist()
    if not len(cols["timestamp"]):
        raise _fail(ep["data"], f"has no rows of episode {ep['index']}")
    return cols


def decode_video(path: Path, start: float, count: int, size: int, episode: int) -> np.ndarray:
    """``count`` frames of an mp4 from time ``start`` (seconds), squared and resized to ``size``."""
    import av

    from tpil.data.importers import square

    frames: list[np.ndarray] = []
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            if start > 0 and stream.time_base is not None:
                container.seek(int(start / stream.time_base), stream=stream, backward=True)
            for frame in container.decode(stream):
                if frame.time is not None and frame.time < start - 1e-4:
                    continue
                frames.append(square(frame.to_ndarray(format="rgb24"), size))
                if len(frames) == count:
                    break
    except FileNotFoundError:
        raise _fail(path, "missing; the dataset is incomplete") from None
    except (av.FFmpegError, OSError) as e:
        raise _fail(path, f"cannot be decoded ({type(e).__name__}: the file may be truncated); "
                          "restore it from the dataset's source") from None  # fmt: skip
    if len(frames) < count:
        raise _fail(path, f"has {len(frames)} frames of episode {episode} from {start:.3f} s, fewer than its "
                          f"{count} rows; the video is incomplete")  # fmt: skip
    return np.stack(frames)


def _image_camera(values: list[Any], size: int, where: Path) -> np.ndarray:
    from PIL import Image

    from tpil.data.importers import square

    out = []
    for v in values:
        raw = bytes(v.get("bytes") or b"") if isinstance(v, dict) else bytes(v)
        try:
            out.append(square(np.asarray(Image.open(io.BytesIO(raw)).convert("RGB")), size))
        except Exception as e:  # Pillow raises many types for bad bytes
            raise _fail(where, f"an image cannot be decoded ({type(e).__name__})") from None
    return np.stack(out)


def _camera(
    ep: dict[str, Any], rows: dict[str, Any], key: str, info: dict[str, Any], size: int
) -> np.ndarray:
    n = len(rows["timestamp"])
    if info["features"][key]["dtype"] == "image":
        return _image_camera(rows[key], size, ep["data"])
    path, start = ep["videos"][key]
    return decode_video(path, start + float(rows["timestamp"][0]), n, size, ep["index"])


def import_lerobot(cfg: Any) -> dict[str, Any]:
    """``tpil import lerobot``: every episode of ``cfg.src`` into ``cfg.out``; returns the summary."""
    root = Path(cfg.src)
    if not root.is_dir():
        raise TpilError(f"{root}: no such folder")
    info = read_info(root)
    if not cfg.fpv:
        raise TpilError(f"--fpv: name the first-person camera; the cameras of {root} are "
                        f"{', '.join(cameras(info)) or '(none)'}")  # fmt: skip
    if not cfg.tpv:
        raise TpilError(f"--tpv: name at least one third-person camera; the cameras of {root} are "
                        f"{', '.join(cameras(info)) or '(none)'}")  # fmt: skip
    _check_keys(root, info, [cfg.fpv], "--fpv")
    _check_keys(root, info, list(cfg.tpv), "--tpv")
    keys = [cfg.fpv, *cfg.tpv]
    eps = episodes(root, info, keys)
    if not eps:
        raise _fail(root, "lists no episodes")
    ours: dict[str, Any] = info["tpil"] if isinstance(info.get("tpil"), dict) else {}
    names = {int(k): v for k, v in (ours.get("episodes") or {}).items()}
    name_of = {e["index"]: names.get(e["index"], {}).get("name", f"episode_{e['index']:06d}") for e in eps}
    split = assign_split(list(name_of.values()), cfg.test_fraction, cfg.seed)
    env_id = str(ours.get("env_id", "import"))
    tasks = sorted({t for e in eps for t in e["tasks"]})
    config = {"import": "lerobot", "src": str(root.resolve()), "codebase_version": info["codebase_version"],
              "fpv": cfg.fpv, "tpv": list(cfg.tpv), "size": cfg.size, "seed": cfg.seed,
              "test_fraction": cfg.test_fraction, "tasks": tasks, "source_fps": info.get("fps")}  # fmt: skip
    attrs = {"tpv_rig": str(ours.get("rig", "unknown")), "split_seed": cfg.seed,
             "test_fraction": cfg.test_fraction, "tasks": json.dumps(tasks),
             "source": str(root.resolve())}  # fmt: skip
    fps = float(info.get("fps") or cfg.fps)
    with DatasetWriter(cfg.out, env_id, cfg.size, fps, config, cfg.overwrite, attrs) as w:
        for e in eps:
            rows = _episode_rows(e, keys, info)
            fpv = _camera(e, rows, cfg.fpv, info, cfg.size)
            tpv = np.stack([_camera(e, rows, k, info, cfg.size) for k in cfg.tpv])
            n = len(fpv)
            actions = rows.get("action", np.zeros((n, 0), np.float32))
            if actions.dtype != np.int64:
                actions = actions.reshape(n, -1)
            states = {"observation_state": rows["observation.state"]} if "observation.state" in rows else {}
            meta = names.get(e["index"], {})
            a = {"split": str(meta.get("split", split[name_of[e["index"]]])), "source_episode": e["index"],
                 "tasks": json.dumps(e["tasks"])}  # fmt: skip
            a |= {k: v for k, v in meta.items() if k not in ("name", "split")}
            w.write_trajectory(name_of[e["index"]], fpv, tpv, actions, states, a)
    with open_dataset(cfg.out) as ds:
        return ds.summary()


# ---- export: v3.0 -------------------------------------------------------------------------------------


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
        return {"min": f(v.min(0)), "max": f(v.max(0)), "mean": f(v.mean(0)), "std": f(v.std(0)),
                "count": [int(x.shape[0])]}  # fmt: skip
    v = x.reshape(len(x), -1).astype(np.float64)
    return {"min": v.min(0).tolist(), "max": v.max(0).tolist(), "mean": v.mean(0).tolist(),
            "std": v.std(0).tolist(), "count": [len(x)]}  # fmt: skip


def export_lerobot(file: str, dest: str) -> int:
    """A tpil dataset as a LeRobot v3.0 dataset in the new folder ``dest``; returns the frames written."""
    out = Path(dest)
    if out.exists() and any(out.iterdir()):
        raise TpilError(f"{out}: exists and is not empty; export into a new folder")
    with Claim(out, "DEST"):
        tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
        try:
            n = _write_v30(file, tmp)
            publish(tmp, out, overwrite=False, flag="DEST")
        except OSError as e:
            raise disk_error(e, out, "DEST") from None
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return n


def _write_v30(file: str, root: Path) -> int:
    import pyarrow as pa
    import pyarrow.parquet as pq

    with open_dataset(file) as ds:
        trajs = list(ds)
        fps = float(ds.attrs.get("fps", 10.0))
        V, S = trajs[0].num_views, ds.image_size
        keys = [FPV_KEY] + [f"observation.images.tpv_{v}" for v in range(V)]
        videos: dict[str, list[np.ndarray]] = {k: [] for k in keys}
        rows: dict[str, list[Any]] = {c: [] for c in ("action", "timestamp", "frame_index", "episode_index",
                                                     "index", "task_index")}  # fmt: skip
        task = str(ds.env_id)
        eps: list[dict[str, Any]] = []
        meta: dict[str, Any] = {}
        index = 0
        actions_all = []
        for e, t in enumerate(trajs):
            fpv, tpv, act = np.asarray(t.fpv), np.asarray(t.tpv), np.asarray(t.actions)
            n = len(fpv)
            videos[FPV_KEY].append(fpv)
            for v in range(V):
                videos[f"observation.images.tpv_{v}"].append(tpv[v])
            discrete = act.ndim == 1 and np.issubdtype(act.dtype, np.integer)
            act = act.astype(np.int64) if discrete else act.reshape(n, -1).astype(np.float32)
            actions_all.append(act)
            rows["action"] += act.tolist()
            rows["timestamp"] += (np.arange(n) / fps).astype(np.float32).tolist()
            rows["frame_index"] += list(range(n))
            rows["episode_index"] += [e] * n
            rows["index"] += list(range(index, index + n))
            rows["task_index"] += [0] * n
            eps.append({"episode_index": e, "tasks": [task], "length": n, "data/chunk_index": 0,
                        "data/file_index": 0, "dataset_from_index": index,
                        "dataset_to_index": index + n})  # fmt: skip
            attrs = t.attrs
            meta[str(e)] = {"name": t.name, "split": t.split, **{k: _jsonable(attrs[k]) for k in
                            ("seed", "success") if k in attrs}}  # fmt: skip
            index += n
        starts = {k: _encode(root / "videos" / k / "chunk-000" / "file-000.mp4", frames, fps)
                  for k, frames in videos.items()}  # fmt: skip
        for e, ep in enumerate(eps):
            for k in keys:
                ep |= {f"videos/{k}/chunk_index": 0, f"videos/{k}/file_index": 0,
                       f"videos/{k}/from_timestamp": starts[k][e],
                       f"videos/{k}/to_timestamp": starts[k][e] + ep["length"] / fps}  # fmt: skip
        discrete = actions_all[0].ndim == 1
        A = 1 if discrete else actions_all[0].shape[1]
        (root / "data" / "chunk-000").mkdir(parents=True, exist_ok=True)
        action_type = pa.int64() if discrete else pa.list_(pa.float32(), A)
        schema = pa.schema([("action", action_type), ("timestamp", pa.float32()),
                            ("frame_index", pa.int64()), ("episode_index", pa.int64()), ("index", pa.int64()),
                            ("task_index", pa.int64())])  # fmt: skip
        pq.write_table(pa.table(rows, schema=schema), root / "data" / "chunk-000" / "file-000.parquet")
        (root / "meta" / "episodes" / "chunk-000").mkdir(parents=True, exist_ok=True)
        pq.write_table(
            pa.Table.from_pylist(eps), root / "meta" / "episodes" / "chunk-000" / "file-000.parquet"
        )
        _write_tasks(root / "meta" / "tasks.parquet", [task])
        video_info = {
            "video.height": S,
            "video.width": S,
            "video.codec": "h264",
            "video.pix_fmt": "yuv444p",
            "video.is_depth_map": False,
            "video.fps": fps,
            "video.channels": 3,
            "has_audio": False,
        }
        feat: dict[str, dict[str, Any]] = {
            k: {"dtype": "video", "shape": [S, S, 3], "names": ["height", "width", "channels"],
                "info": video_info} for k in keys}  # fmt: skip
        feat["action"] = {"dtype": "int64" if discrete else "float32", "shape": [A], "names": None}
        for c in ("timestamp",):
            feat[c] = {"dtype": "float32", "shape": [1], "names": None}
        for c in ("frame_index", "episode_index", "index", "task_index"):
            feat[c] = {"dtype": "int64", "shape": [1], "names": None}
        info = {"codebase_version": "v3.0", "robot_type": str(ds.env_id), "total_episodes": len(eps),
                "total_frames": index, "total_tasks": 1, "chunks_size": CHUNKS_SIZE,
                "data_files_size_in_mb": 100, "video_files_size_in_mb": 500, "fps": fps,
                "splits": {"train": f"0:{len(eps)}"},
                "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
                "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
                "features": feat,
                "tpil": {"env_id": str(ds.env_id), "rig": str(ds.attrs.get("tpv_rig", "unknown")),
                         "fpv": FPV_KEY, "tpv": keys[1:], "episodes": meta}}  # fmt: skip
        stats = {FPV_KEY: _stats(np.concatenate(videos[FPV_KEY]), image=True)}
        stats |= {k: _stats(np.concatenate(videos[k]), image=True) for k in keys[1:]}
        stats["action"] = _stats(np.concatenate(actions_all))
        for c in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
            stats[c] = _stats(np.asarray(rows[c], dtype=np.float64))
        (root / "meta" / "info.json").write_text(json.dumps(info, indent=2))
        (root / "meta" / "stats.json").write_text(json.dumps(stats))
        return index * len(keys)


def _jsonable(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


def _write_tasks(path: Path, tasks: list[str]) -> None:
    """``meta/tasks.parquet`` as LeRobot's pandas writes it: the task string is the (named) index."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    pandas_meta = {"index_columns": ["task"], "column_indexes": [],
                   "columns": [{"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
                                "numpy_type": "int64", "metadata": None},
                               {"name": "task", "field_name": "task", "pandas_type": "unicode",
                                "numpy_type": "object", "metadata": None}],
                   "creator": {"library": "pyarrow", "version": pa.__version__}}  # fmt: skip
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), "task": pa.array(tasks)})
    table = table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})
    pq.write_table(table, path)
