"""LeRobot datasets in and out (``tpil import lerobot``, ``tpil export lerobot``): a v2.1 dataset the test
writes itself in that layout, a v3.0 one from ``tpil export``, the round trip, and every bad input.

The codec's error is stated, not assumed: tpil exports lossless H.264 (yuv444p, CRF 0), where the RGB <->
YUV conversion alone moves a pixel by at most 2 levels (under 1 on average); the v2.1 fixture's
flat-coloured frames decode within 2 levels."""

from __future__ import annotations

import io
import json
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from cli_harness import assert_refused, cli

from tpil.data.dataset import open_dataset

FPS = 10


def colour(e: int, t: int, cam: int) -> np.ndarray:
    """A flat (48, 64) frame whose colour names its episode, step and camera."""
    return np.full((48, 64, 3), (20 + 40 * e, 10 + 12 * t, 60 + 90 * cam), dtype=np.uint8)


def write_mp4(path: Path, frames: list[np.ndarray]) -> None:
    import av

    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as out:
        s = out.add_stream("libx264", rate=Fraction(FPS))
        s.width, s.height, s.pix_fmt = frames[0].shape[1], frames[0].shape[0], "yuv444p"
        s.options = {"crf": "0"}
        for i, f in enumerate(frames):
            vf = av.VideoFrame.from_ndarray(f, format="rgb24")
            vf.pts, vf.time_base = i, Fraction(1, FPS)
            for p in s.encode(vf):
                out.mux(p)
        for p in s.encode():
            out.mux(p)


def png(frame: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(frame).save(buf, format="PNG")
    return buf.getvalue()


LENGTHS = (5, 7, 4)


def write_v21(root: Path, lengths: tuple[int, ...] = LENGTHS) -> Path:
    """A LeRobot v2.1 dataset: a wrist camera in mp4s, a front camera as PNG bytes in the parquet, actions
    (2-d) and a 3-d state; one parquet and one mp4 per episode, episodes.jsonl and tasks.jsonl."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    info = {
        "codebase_version": "v2.1", "fps": FPS, "chunks_size": 1000, "total_episodes": len(lengths),
        "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
        "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4",
        "features": {
            "observation.images.wrist": {"dtype": "video", "shape": [48, 64, 3]},
            "observation.images.front": {"dtype": "image", "shape": [48, 64, 3]},
            "action": {"dtype": "float32", "shape": [2]},
            "observation.state": {"dtype": "float32", "shape": [3]},
            "timestamp": {"dtype": "float32", "shape": [1]},
        },
    }  # fmt: skip
    (root / "meta").mkdir(parents=True)
    (root / "meta" / "info.json").write_text(json.dumps(info))
    eps = [{"episode_index": e, "tasks": [f"pick the cube {e}"], "length": n} for e, n in enumerate(lengths)]
    (root / "meta" / "episodes.jsonl").write_text("\n".join(json.dumps(e) for e in eps) + "\n")
    (root / "meta" / "tasks.jsonl").write_text(json.dumps({"task_index": 0, "task": "pick the cube"}) + "\n")
    for e, n in enumerate(lengths):
        write_mp4(root / f"videos/chunk-000/observation.images.wrist/episode_{e:06d}.mp4",
                  [colour(e, t, 0) for t in range(n)])  # fmt: skip
        table = pa.table({
            "observation.images.front": [{"bytes": png(colour(e, t, 1)), "path": None} for t in range(n)],
            "action": [[e + 0.25 * t, -t / 3] for t in range(n)],
            "observation.state": [[e, t, 0.5] for t in range(n)],
            "timestamp": [t / FPS for t in range(n)],
            "frame_index": list(range(n)),
            "episode_index": [e] * n,
        })  # fmt: skip
        (root / "data/chunk-000").mkdir(parents=True, exist_ok=True)
        pq.write_table(table, root / f"data/chunk-000/episode_{e:06d}.parquet")
    return root


def import_args(src: Path, out: Path, *extra: str) -> list[str]:
    return ["import", "lerobot", str(src), "--fpv", "observation.images.wrist", "--tpv",
            "observation.images.front", "--size", "32", "--out", str(out), *extra]  # fmt: skip


def test_a_v21_dataset_imports_with_its_frames_actions_and_episodes(tmp_path: Path) -> None:
    from tpil.data.images import square

    src = write_v21(tmp_path / "v21")
    r = cli(*import_args(src, tmp_path / "in.h5"))
    assert r.code == 0, r.err
    with open_dataset(tmp_path / "in.h5") as ds:
        assert ds.names == [f"episode_{e:06d}" for e in range(3)] and ds.env_id == "import"
        assert json.loads(ds.attrs["tasks"]) == ["pick the cube 0", "pick the cube 1", "pick the cube 2"]
        assert ds.attrs["fps"] == FPS and "v21" in ds.attrs["source"]
        for e, n in enumerate(LENGTHS):
            t = ds[f"episode_{e:06d}"]
            assert t.length == n and t.num_views == 1  # the episode's boundaries: its own rows only
            want_fpv = np.stack([square(colour(e, k, 0), 32) for k in range(n)])
            want_tpv = np.stack([square(colour(e, k, 1), 32) for k in range(n)])
            assert np.abs(np.asarray(t.fpv, int) - want_fpv).max() <= 2  # the mp4: flat colours
            np.testing.assert_array_equal(t.tpv[0], want_tpv)  # the PNGs: exact
            np.testing.assert_array_equal(t.actions, np.float32([[e + 0.25 * k, -k / 3] for k in range(n)]))
            np.testing.assert_array_equal(
                t.state("observation_state"), np.float32([[e, k, 0.5] for k in range(n)])
            )
            assert json.loads(t.attrs["tasks"]) == [f"pick the cube {e}"] and t.attrs["source_episode"] == e


def test_export_then_import_keeps_episodes_actions_splits_env_and_pixels(
    tiny_dataset: Path, tmp_path: Path
) -> None:
    """The round trip through v3.0: several episodes share one parquet and one mp4 per camera, so the
    import reads each episode's rows and video span from meta/episodes."""
    import pyarrow.parquet as pq

    out = tmp_path / "lr"
    r = cli("export", "lerobot", str(tiny_dataset), str(out))
    assert r.code == 0, r.err
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["tpil"]["env_id"] == "tpil/PandaPick-v0"
    cams = [
        "observation.images.fpv",
        "observation.images.tpv_0",
        "observation.images.tpv_1",
        "observation.images.tpv_2",
    ]
    assert [k for k, f in info["features"].items() if f["dtype"] == "video"] == cams
    stats = json.loads((out / "meta" / "stats.json").read_text())
    assert np.asarray(stats["observation.images.fpv"]["mean"]).shape == (3, 1, 1)
    eps = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["dataset_to_index"] - e["dataset_from_index"] for e in eps] == [e["length"] for e in eps]
    assert eps[1]["videos/observation.images.fpv/from_timestamp"] == pytest.approx(
        eps[0]["length"] / info["fps"]
    )
    tasks = pq.read_table(out / "meta/tasks.parquet")
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == [
        "task"
    ]  # as LeRobot's pandas reads it

    back = tmp_path / "back.h5"
    r = cli("import", "lerobot", str(out), "--fpv", cams[0], "--tpv", ",".join(cams[1:]), "--size", "32",
            "--out", str(back))  # fmt: skip
    assert r.code == 0, r.err
    with open_dataset(tiny_dataset) as a, open_dataset(back) as b:
        assert b.names == a.names and b.env_id == a.env_id and len(b) == len(a) == len(eps)
        for t in a:
            u = b[t.name]
            assert u.split == t.split and u.length == t.length
            np.testing.assert_array_equal(u.actions, t.actions)
            for got, want in ((u.fpv, t.fpv), (u.tpv, t.tpv)):
                err = np.abs(np.asarray(got, int) - np.asarray(want, int))
                assert err.max() <= 2 and err.mean() < 1.0  # the stated codec error


def test_an_imported_panda_dataset_trains_and_serves_as_a_demonstration(
    tiny_dataset: Path, tmp_path: Path
) -> None:
    from cli_harness import train_tiny

    from tpil.rl.demo import Encoders, load_demo

    out = tmp_path / "lr"
    assert cli("export", "lerobot", str(tiny_dataset), str(out)).code == 0
    cams = ",".join(f"observation.images.tpv_{v}" for v in range(3))
    back = tmp_path / "back.h5"
    r = cli("import", "lerobot", str(out), "--fpv", "observation.images.fpv", "--tpv", cams, "--size", "32",
            "--out", str(back))  # fmt: skip
    assert r.code == 0, r.err
    run = train_tiny(back, tmp_path / "rep")  # tpil train on the imported dataset
    enc = Encoders(str(run))
    demo = load_demo(enc, "tpv", None, "0", str(back))  # what imitate --data reads: env, test split, frames
    assert demo["env_id"] == "tpil/PandaPick-v0" and demo["name"] == "traj_0002" and demo["h"].shape[1] == 16


def test_bad_lerobot_inputs_give_one_line_and_write_nothing(tmp_path: Path) -> None:
    import shutil

    good = write_v21(tmp_path / "good", lengths=(4, 5))
    out = tmp_path / "x.h5"

    def variant(name: str) -> Path:
        d = tmp_path / name
        shutil.copytree(good, d)
        return d

    d = variant("no-info")
    (d / "meta" / "info.json").unlink()
    cases = [(d, "info.json: missing")]
    d = variant("bad-info")
    (d / "meta" / "info.json").write_text("{not json")
    cases.append((d, "info.json: unreadable"))
    d = variant("old")
    info = json.loads((d / "meta" / "info.json").read_text())
    (d / "meta" / "info.json").write_text(json.dumps({**info, "codebase_version": "v1.6"}))
    cases.append((d, "codebase_version v1.6 is not supported"))
    d = variant("short")  # a video with fewer frames than its episode's rows
    write_mp4(
        d / "videos/chunk-000/observation.images.wrist/episode_000001.mp4",
        [colour(1, t, 0) for t in range(3)],
    )
    cases.append((d, "has 3 frames of episode 1", "fewer than its 5 rows"))
    d = variant("truncated")
    mp4 = d / "videos/chunk-000/observation.images.wrist/episode_000000.mp4"
    mp4.write_bytes(mp4.read_bytes()[: len(mp4.read_bytes()) // 3])
    cases.append((d, "episode_000000.mp4"))
    d = variant("no-column")
    import pyarrow.parquet as pq

    p = d / "data/chunk-000/episode_000001.parquet"
    pq.write_table(pq.read_table(p).drop(["timestamp"]), p)
    cases.append((d, "episode_000001.parquet: has no column 'timestamp'"))
    for src, *needles in cases:
        assert_refused(cli(*import_args(src, out)), *needles)
        assert not out.exists() and not list(tmp_path.glob("*.h5*"))
    r = cli("import", "lerobot", str(good), "--fpv", "observation.images.top", "--tpv",
            "observation.images.front", "--out", str(out))  # fmt: skip
    assert_refused(
        r,
        "--fpv: 'observation.images.top' is not a camera",
        "observation.images.wrist, observation.images.front",
    )
    assert not out.exists()
