"""Outside data: the ftpv round trip is exact, videos import, bad folders are refused in one line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tpil.data.dataset import open_dataset
from tpil.data.importers import ImportConfig, export_ftpv, import_dataset, square
from tpil.errors import TpilError


def test_ftpv_round_trip_gives_the_same_arrays(tiny_dataset: Path, tmp_path: Path) -> None:
    n = export_ftpv(str(tiny_dataset), str(tmp_path / "ftpv"))
    assert (tmp_path / "ftpv" / "traj_0000" / "tpv" / "view_0002" / "000011.png").exists()
    out = tmp_path / "back.h5"
    import_dataset(ImportConfig("ftpv", str(tmp_path / "ftpv"), str(out), size=32))
    with open_dataset(tiny_dataset) as a, open_dataset(out) as b:
        assert a.names == b.names and b.env_id == "import"
        assert n == sum(t.length * (1 + t.num_views) for t in a)
        for name in a.names:
            np.testing.assert_array_equal(np.asarray(a[name].fpv), np.asarray(b[name].fpv))
            np.testing.assert_array_equal(np.asarray(a[name].tpv), np.asarray(b[name].tpv))
            assert a[name].split == b[name].split  # the same seeded split by trajectory


def test_square_crops_the_centre_then_resizes() -> None:
    frame = np.zeros((40, 60, 3), np.uint8)
    frame[:, 10:50] = 200  # the centre 40 x 40 block
    assert square(frame, 40).min() == 200  # the crop keeps exactly the centre
    assert square(frame, 20).shape == (20, 20, 3) and abs(int(square(frame, 20).mean()) - 200) <= 1


def test_videos_import(tmp_path: Path) -> None:
    import imageio.v3 as iio

    rng = np.random.default_rng(0)
    traj = tmp_path / "vids" / "run_a"
    traj.mkdir(parents=True)
    clip = (
        np.repeat(np.linspace(0, 255, 8).astype(np.uint8)[:, None, None, None], 32, 1)
        .repeat(48, 2)
        .repeat(3, 3)
    )
    for name in ("fpv.mp4", "tpv_0.mp4", "tpv_1.mp4"):
        iio.imwrite(
            traj / name, np.clip(clip + rng.integers(0, 3, clip.shape), 0, 255).astype(np.uint8), fps=10
        )
    out = tmp_path / "v.h5"
    import_dataset(ImportConfig("videos", str(tmp_path / "vids"), str(out), size=16, test_fraction=0.0))
    with open_dataset(out) as ds:
        t = ds["run_a"]
        assert t.fpv.shape == (8, 16, 16, 3) and t.tpv.shape == (2, 8, 16, 16, 3)
        # the brightness ramp survives the codec
        assert np.abs(np.asarray(t.fpv).mean(axis=(1, 2, 3)) - np.linspace(0, 255, 8)).max() < 12


def _frames(folder: Path, n: int, size: tuple[int, int] = (16, 16)) -> None:
    import imageio.v3 as iio

    folder.mkdir(parents=True)
    for i in range(n):
        iio.imwrite(folder / f"{i:06d}.png", np.full((*size, 3), i * 10, np.uint8), plugin="pillow")


def test_bad_folders(tmp_path: Path) -> None:
    def run(src: Path, trim: bool = False) -> None:
        import_dataset(ImportConfig("ftpv", str(src), str(tmp_path / "x.h5"), size=16, trim=trim))

    (tmp_path / "empty").mkdir()
    with pytest.raises(TpilError, match="no trajectory folders"):
        run(tmp_path / "empty")
    a = tmp_path / "counts" / "a"
    _frames(a / "fpv", 5)
    _frames(a / "tpv" / "view_0000", 4)
    with pytest.raises(TpilError, match=r"different frame counts \{'fpv': 5, 'view_0000': 4\}.*--trim"):
        run(tmp_path / "counts")
    assert not (tmp_path / "x.h5").exists() and not list(tmp_path.glob("x.h5.tmp*"))  # nothing half-written
    run(tmp_path / "counts", trim=True)
    with open_dataset(tmp_path / "x.h5") as ds:
        assert ds["a"].length == 4
    (tmp_path / "x.h5").unlink()
    b = tmp_path / "nofpv" / "b"
    _frames(b / "tpv" / "view_0000", 3)
    with pytest.raises(TpilError, match="has no fpv folder"):
        run(tmp_path / "nofpv")
    c = tmp_path / "sizes" / "c"
    _frames(c / "fpv", 2)
    _frames(c / "tpv" / "view_0000", 2)
    import imageio.v3 as iio

    iio.imwrite(c / "fpv" / "000001.png", np.zeros((20, 16, 3), np.uint8), plugin="pillow")
    with pytest.raises(TpilError, match="different sizes"):
        run(tmp_path / "sizes")
    d = tmp_path / "broken" / "d"
    _frames(d / "fpv", 2)
    _frames(d / "tpv" / "view_0000", 2)
    (d / "fpv" / "000001.png").write_bytes(b"not a png")
    with pytest.raises(TpilError, match="000001.png: cannot read this image"):
        run(tmp_path / "broken")


def test_imported_data_trains_but_does_not_imitate(tmp_path: Path) -> None:
    from tpil.train import TrainConfig, train

    for name in ("t0", "t1", "t2"):
        _frames(tmp_path / "src" / name / "fpv", 12)
        for v in range(2):
            _frames(tmp_path / "src" / name / "tpv" / f"view_{v:04d}", 12)
    data = tmp_path / "imp.h5"
    args = ["import", "ftpv", str(tmp_path / "src"), "--out", str(data), "--size", "16"]
    r = subprocess.run([sys.executable, "-m", "tpil.cli", *args], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    run = tmp_path / "rep"
    cfg = TrainConfig(
        data=str(data), out=str(run), steps=2, k=4, xi=2, groups=1, h_groups=1, h_views=2, width=4
    )
    train(cfg, progress=False)
    args = ["imitate", str(run), "--steps", "8"]
    r = subprocess.run([sys.executable, "-m", "tpil.cli", *args], capture_output=True, text=True)
    assert r.returncode == 2 and "no environment" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_shards_merge_into_the_file_of_one_run(tmp_path: Path) -> None:
    from tpil.data.collect import CollectConfig, collect
    from tpil.data.merge import MergeConfig, merge

    base = {"trajectories": 5, "views": 2, "size": 16, "env_kwargs": {"max_steps": 4}}
    collect(CollectConfig(**base, out=str(tmp_path / "one.h5"), workers=1), progress=False)
    for i in range(2):
        collect(
            CollectConfig(**base, out=str(tmp_path / f"s{i}.h5"), shard=f"{i}/2", workers=1), progress=False
        )
    with open_dataset(tmp_path / "s1.h5") as s1:
        assert s1.names == ["traj_0001", "traj_0003"] and s1.attrs["shard"] == "1/2"
    merge(MergeConfig((str(tmp_path / "s1.h5"), str(tmp_path / "s0.h5")), str(tmp_path / "all.h5")))
    with open_dataset(tmp_path / "one.h5") as a, open_dataset(tmp_path / "all.h5") as b:
        assert a.names == b.names
        for name in a.names:
            for key in ("fpv", "tpv", "actions"):
                np.testing.assert_array_equal(np.asarray(a[name].group[key]), np.asarray(b[name].group[key]))
            for key in a[name].group["state"]:
                np.testing.assert_array_equal(a[name].state(key), b[name].state(key))
            ta, tb = a[name].attrs, b[name].attrs  # seed, split, success, cameras
            assert ta.keys() == tb.keys() and all(np.array_equal(ta[k], tb[k]) for k in ta)
        assert "shard" not in b.attrs and b.summary() | {"path": ""} == a.summary() | {"path": ""}
    # shards of another collection, a repeated shard, a bad --shard
    collect(
        CollectConfig(**{**base, "size": 32}, out=str(tmp_path / "big.h5"), shard="0/2", workers=1),
        progress=False,
    )
    with pytest.raises(TpilError, match="image_size"):
        merge(MergeConfig((str(tmp_path / "s0.h5"), str(tmp_path / "big.h5")), str(tmp_path / "bad.h5")))
    with pytest.raises(TpilError, match="traj_0000 is also in"):
        merge(MergeConfig((str(tmp_path / "s0.h5"), str(tmp_path / "s0.h5")), str(tmp_path / "bad.h5")))
    assert not (tmp_path / "bad.h5").exists()
    with pytest.raises(TpilError, match="--shard must be i/n"):
        CollectConfig(shard="3/2")


def test_compression_and_chunking_keep_the_frames(tmp_path: Path) -> None:
    from tpil.data.collect import CollectConfig, collect

    base = {"trajectories": 2, "views": 2, "size": 16, "workers": 1, "env_kwargs": {"max_steps": 4}}
    collect(CollectConfig(**base, out=str(tmp_path / "lzf.h5")), progress=False)
    collect(
        CollectConfig(**base, out=str(tmp_path / "gz.h5"), compression="gzip", chunk_frames=1), progress=False
    )
    with open_dataset(tmp_path / "lzf.h5") as a, open_dataset(tmp_path / "gz.h5") as b:
        g = b[b.names[0]].group
        assert g["fpv"].compression == "gzip" and g["fpv"].chunks[0] == 1 and g["tpv"].chunks[:2] == (1, 1)
        assert a[a.names[0]].group["fpv"].compression == "lzf"
        for name in a.names:
            np.testing.assert_array_equal(np.asarray(a[name].tpv), np.asarray(b[name].tpv))
    with pytest.raises(TpilError, match="--compression"):
        CollectConfig(compression="zip")
