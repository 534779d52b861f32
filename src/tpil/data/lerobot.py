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
from pathlib import Path
from typing import Any

import numpy as np

from tpil.data.dataset import DatasetWriter, assign_split, open_dataset
from tpil.data.images import square
from tpil.errors import TpilError

CAMERA_DTYPES = ("video", "image")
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
            raise TpilError(
                f"{flag}: {k!r} is not a camera of {root / 'meta' / 'info.json'}; its cameras "
                f"are {', '.join(known) or '(none)'}"
            )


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


def _videos(keys: list[str], info: dict[str, Any]) -> list[str]:
    return [k for k in keys if info["features"][k]["dtype"] == "video"]


def _episodes_v2(root: Path, info: dict[str, Any], keys: list[str]) -> list[dict[str, Any]]:
    chunk = int(info.get("chunks_size", CHUNKS_SIZE))
    out = []
    for e in _jsonl(root / "meta" / "episodes.jsonl"):
        i = int(e["episode_index"])
        data = root / info["data_path"].format(episode_chunk=i // chunk, episode_index=i)
        where = {
            k: info["video_path"].format(episode_chunk=i // chunk, video_key=k, episode_index=i)
            for k in _videos(keys, info)
        }
        out.append(
            {
                "index": i,
                "tasks": list(e.get("tasks", [])),
                "data": data,
                "rows": None,
                "videos": {k: (root / w, 0.0) for k, w in where.items()},
            }
        )
    return out


def _episodes_v3(root: Path, info: dict[str, Any], keys: list[str]) -> list[dict[str, Any]]:
    files = sorted((root / "meta" / "episodes").glob("**/*.parquet"))
    if not files:
        raise _fail(
            root / "meta" / "episodes", "holds no parquet files; a v3.0 dataset lists its episodes there"
        )
    need = ["episode_index", "data/chunk_index", "data/file_index", "dataset_from_index", "dataset_to_index"]
    for k in _videos(keys, info):
        need += [f"videos/{k}/chunk_index", f"videos/{k}/file_index", f"videos/{k}/from_timestamp"]
    out = []
    for f in files:
        for r in _read_parquet(f, need).to_pylist():
            data = root / info["data_path"].format(
                chunk_index=r["data/chunk_index"], file_index=r["data/file_index"]
            )
            videos = {}
            for k in _videos(keys, info):
                where = info["video_path"].format(
                    video_key=k,
                    chunk_index=r[f"videos/{k}/chunk_index"],
                    file_index=r[f"videos/{k}/file_index"],
                )
                videos[k] = (root / where, float(r[f"videos/{k}/from_timestamp"]))
            span = (int(r["dataset_from_index"]), int(r["dataset_to_index"]))
            out.append(
                {
                    "index": int(r["episode_index"]),
                    "tasks": list(r.get("tasks") or []),
                    "data": data,
                    "rows": span,
                    "videos": videos,
                }
            )
    return out


def episodes(root: Path, info: dict[str, Any], keys: list[str]) -> list[dict[str, Any]]:
    """Per episode, in order: ``index``, ``tasks``, the parquet ``data`` file, the rows ``rows`` (v3.0:
    the ``index`` range; v2.x: None, the whole file) and per video camera ``(mp4, from_timestamp)``."""
    read = _episodes_v2 if str(info["codebase_version"]).startswith("v2.") else _episodes_v3
    return sorted(read(root, info, keys), key=lambda e: e["index"])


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
        raise _fail(
            path,
            f"cannot be decoded ({type(e).__name__}: the file may be truncated); "
            "restore it from the dataset's source",
        ) from None
    if len(frames) < count:
        raise _fail(
            path,
            f"has {len(frames)} frames of episode {episode} from {start:.3f} s, fewer than its "
            f"{count} rows; the video is incomplete",
        )
    return np.stack(frames)


def _image_camera(values: list[Any], size: int, where: Path) -> np.ndarray:
    from PIL import Image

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


def _check_cameras(root: Path, info: dict[str, Any], cfg: Any) -> None:
    listed = ", ".join(cameras(info)) or "(none)"
    if not cfg.fpv:
        raise TpilError(f"--fpv: name the first-person camera; the cameras of {root} are {listed}")
    if not cfg.tpv:
        raise TpilError(f"--tpv: name at least one third-person camera; the cameras of {root} are {listed}")
    _check_keys(root, info, [cfg.fpv], "--fpv")
    _check_keys(root, info, list(cfg.tpv), "--tpv")


def _trajectory(e: dict[str, Any], info: dict[str, Any], cfg: Any) -> tuple[Any, ...]:
    """(fpv, tpv, actions, observation.state or None) of one episode."""
    rows = _episode_rows(e, [cfg.fpv, *cfg.tpv], info)
    fpv = _camera(e, rows, cfg.fpv, info, cfg.size)
    tpv = np.stack([_camera(e, rows, k, info, cfg.size) for k in cfg.tpv])
    n = len(fpv)
    actions = rows.get("action", np.zeros((n, 0), np.float32))
    if actions.dtype != np.int64:
        actions = actions.reshape(n, -1)
    state = rows.get("observation.state")
    return fpv, tpv, actions, state


def import_lerobot(cfg: Any) -> dict[str, Any]:
    """``tpil import lerobot``: every episode of ``cfg.src`` into ``cfg.out``; returns the summary. A
    dataset exported by tpil (``info.json``'s ``tpil`` key) gets its env id, names and splits back."""
    root = Path(cfg.src)
    if not root.is_dir():
        raise TpilError(f"{root}: no such folder")
    info = read_info(root)
    _check_cameras(root, info, cfg)
    eps = episodes(root, info, [cfg.fpv, *cfg.tpv])
    if not eps:
        raise _fail(root, "lists no episodes")
    ours: dict[str, Any] = info["tpil"] if isinstance(info.get("tpil"), dict) else {}
    kept = {int(k): v for k, v in (ours.get("episodes") or {}).items()}
    name_of = {e["index"]: kept.get(e["index"], {}).get("name", f"episode_{e['index']:06d}") for e in eps}
    split = assign_split(list(name_of.values()), cfg.test_fraction, cfg.seed)
    tasks = sorted({t for e in eps for t in e["tasks"]})
    source = str(root.resolve())
    config = {
        "import": "lerobot",
        "src": source,
        "codebase_version": info["codebase_version"],
        "fpv": cfg.fpv,
        "tpv": list(cfg.tpv),
        "size": cfg.size,
        "seed": cfg.seed,
        "test_fraction": cfg.test_fraction,
        "tasks": tasks,
        "source_fps": info.get("fps"),
    }
    attrs = {
        "tpv_rig": str(ours.get("rig", "unknown")),
        "split_seed": cfg.seed,
        "test_fraction": cfg.test_fraction,
        "tasks": json.dumps(tasks),
        "source": source,
    }
    env_id, fps = str(ours.get("env_id", "import")), float(info.get("fps") or cfg.fps)
    with DatasetWriter(cfg.out, env_id, cfg.size, fps, config, cfg.overwrite, attrs) as w:
        for e in eps:
            fpv, tpv, actions, state = _trajectory(e, info, cfg)
            meta = kept.get(e["index"], {})
            a = {
                "split": str(meta.get("split", split[name_of[e["index"]]])),
                "source_episode": e["index"],
                "tasks": json.dumps(e["tasks"]),
            }
            a |= {k: v for k, v in meta.items() if k not in ("name", "split")}
            states = {} if state is None else {"observation_state": state}
            w.write_trajectory(name_of[e["index"]], fpv, tpv, actions, states, a)
    with open_dataset(cfg.out) as ds:
        return ds.summary()
