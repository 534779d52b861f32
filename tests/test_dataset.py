from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from tpil.data.dataset import DatasetWriter, assign_split, open_dataset
from tpil.errors import DatasetError, TpilError


def test_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    fpv = rng.integers(0, 256, (6, 16, 16, 3), dtype=np.uint8)
    tpv = rng.integers(0, 256, (2, 6, 16, 16, 3), dtype=np.uint8)
    actions = rng.normal(size=(6, 4)).astype(np.float32)
    path = tmp_path / "d.h5"
    with DatasetWriter(path, "tpil/PandaPick-v0", 16, 24.0, {"k": 1}) as w:
        w.write_trajectory(
            "a", fpv, tpv, actions, {"distance": np.arange(6.0)}, {"split": "train", "seed": 3}
        )
        w.write_trajectory("b", fpv, tpv, actions, {"distance": np.arange(6.0)}, {"split": "test", "seed": 4})
    with open_dataset(path) as ds:
        assert ds.names == ["a", "b"]
        assert ds.env_id == "tpil/PandaPick-v0" and ds.image_size == 16 and ds.config == {"k": 1}
        t = ds["a"]
        np.testing.assert_array_equal(t.fpv[:], fpv)
        np.testing.assert_array_equal(t.tpv[:], tpv)
        np.testing.assert_array_equal(t.actions, actions)
        np.testing.assert_array_equal(t.state("distance"), np.arange(6.0))
        assert t.attrs["seed"] == 3 and t.split == "train"
        assert ds.split_names("test") == ["b"]
        s = ds.summary()
        assert s["frames_total"] == 2 * 6 * 3 and s["split"] == {"train": 1, "test": 1}
        with pytest.raises(DatasetError, match="no trajectory named"):
            ds["zzz"]
        with pytest.raises(DatasetError, match="no state field"):
            t.state("nope")


@pytest.mark.parametrize("n,n_test", [(30, 6), (10, 2), (5, 1), (2, 1), (1, 0)])
def test_split_is_by_trajectory_disjoint_and_seeded(n: int, n_test: int) -> None:
    names = [f"t{i}" for i in range(n)]
    s = assign_split(names, 0.2, seed=0)
    test = {k for k, v in s.items() if v == "test"}
    train = {k for k, v in s.items() if v == "train"}
    assert len(test) == n_test and not (test & train) and (test | train) == set(names)
    assert assign_split(names, 0.2, seed=0) == s
    if n >= 10:
        assert assign_split(names, 0.2, seed=1) != s


def test_interrupted_write_leaves_nothing(tmp_path: Path) -> None:
    path = tmp_path / "d.h5"
    with pytest.raises(RuntimeError), DatasetWriter(path, "x", 16, 1.0, {}) as w:
        w.write_trajectory(
            "a",
            np.zeros((2, 16, 16, 3), np.uint8),
            np.zeros((1, 2, 16, 16, 3), np.uint8),
            np.zeros((2, 4), np.float32),
            {},
            {"split": "train"},
        )
        raise RuntimeError("killed")
    assert list(tmp_path.iterdir()) == []


def test_existing_output_refused_without_overwrite(tmp_path: Path) -> None:
    path = tmp_path / "d.h5"
    path.write_bytes(b"keep me")
    with pytest.raises(TpilError, match="--overwrite"):
        DatasetWriter(path, "x", 16, 1.0, {})
    assert path.read_bytes() == b"keep me"


def test_open_rejects_non_datasets(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="no such file"):
        open_dataset(tmp_path / "missing.h5")
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    with pytest.raises(DatasetError, match="not an HDF5 file"):
        open_dataset(junk)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.create_dataset("x", data=[1, 2])
    with pytest.raises(DatasetError, match="not a tpil dataset"):
        open_dataset(other)


def test_collected_dataset(tiny_dataset: Path) -> None:
    with open_dataset(tiny_dataset) as ds:
        s = ds.summary()
        assert s["trajectories"] == 5 and s["views"]["tpv"] == 3 and s["image_size"] == 32
        assert s["split"] == {"train": 4, "test": 1}
        t = ds[ds.names[0]]
        assert t.fpv.shape == (12, 32, 32, 3) and t.tpv.shape == (3, 12, 32, 32, 3)
        assert t.actions.shape == (12, 4) and t.actions.dtype == np.float32
        assert t.state("ee_position").shape == (12, 3)
        assert t.attrs["tpv_view_matrices"].shape == (3, 16)
        seeds = sorted(int(tr.attrs["seed"]) for tr in ds)
        assert seeds == [0, 1, 2, 3, 4]
        # frames in the file are what the env renders for that seed
        from tpil.envs.panda import PandaPickEnv

        env = PandaPickEnv(image_size=32, max_steps=12)
        obs, _ = env.reset(seed=int(t.attrs["seed"]))
        np.testing.assert_array_equal(obs, t.fpv[0])
        np.testing.assert_array_equal(env.render_tpv([0, 1, 2]), t.tpv[:, 0])
        env.close()
