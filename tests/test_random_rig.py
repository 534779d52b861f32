"""``--rig random``: every trajectory's own cameras, drawn from a stated distribution, stored with it, and
refused when the distribution would leave the cameras blind to the tray."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from tpil.data.collect import CollectConfig, collect
from tpil.envs.cameras import CameraSpec, rig_from_json
from tpil.envs.panda import RandomRig, default_tpv_rig, sees_tray, unseen_tpv_rig
from tpil.envs.panda.rigs import RIG_TARGET


def test_draws_follow_the_stated_distribution() -> None:
    rig = RandomRig()
    rng = np.random.default_rng(3)
    draws = [rig.draw(rng) for _ in range(200)]
    for cams in draws:
        assert len(cams) == 9
        # camera k's yaw lies in the k-th of 9 equal slices of -30..210 (26.67 degrees each)
        for k, c in enumerate(cams):
            assert -30 + k * 240 / 9 <= c.yaw <= -30 + (k + 1) * 240 / 9
    flat = [c for cams in draws for c in cams]
    pitch = np.array([c.pitch for c in flat])
    dist = np.array([c.distance for c in flat])
    fov = np.array([c.fov for c in flat])
    off = np.array([np.subtract(c.target, RIG_TARGET) for c in flat])
    assert pitch.min() >= -75 and pitch.max() <= -12 and dist.min() >= 0.75 and dist.max() <= 1.25
    assert fov.min() >= 50 and fov.max() <= 70 and np.abs(off).max() <= 0.05
    # uniform: the means sit in the middle of the ranges (1800 draws: a standard error of ~0.4 degrees)
    assert pitch.mean() == pytest.approx(-43.5, abs=1.5) and dist.mean() == pytest.approx(1.0, abs=0.01)
    # the default distribution holds the fixed rigs' ranges
    for cam in (*default_tpv_rig(), *unseen_tpv_rig()):
        assert -30 <= cam.yaw <= 210 and -75 <= cam.pitch <= -12 and 0.75 <= cam.distance <= 1.25


def test_sees_tray_tells_a_camera_that_shows_the_tray_from_one_that_does_not() -> None:
    assert all(sees_tray(c) for c in (*default_tpv_rig(), *unseen_tpv_rig()))
    looking_away = CameraSpec(target=(0.45 + 2.0, 0.0, 0.12), distance=1.0, yaw=90.0, pitch=-30.0)
    below_desk = CameraSpec(target=RIG_TARGET, distance=1.0, yaw=90.0, pitch=30.0)
    far = CameraSpec(target=RIG_TARGET, distance=8.0, yaw=90.0, pitch=-30.0)
    assert not sees_tray(looking_away) and not sees_tray(below_desk) and not sees_tray(far)
    assert RandomRig().seeing_share() >= 0.99


@pytest.mark.parametrize(
    ("params", "blamed"),
    [
        ({"jitter": 0.5}, ["jitter"]),
        ({"pitch": (10.0, 30.0)}, ["pitch"]),
        ({"distance": (5.0, 9.0)}, ["distance"]),
    ],
)
def test_a_blind_distribution_names_its_parameter(params: dict, blamed: list[str]) -> None:
    rig = RandomRig.from_dict(params)
    assert rig.blind_parameters() == blamed
    assert RandomRig.from_dict({"pitch": (-70.0, -20.0)}).blind_parameters() == []  # narrower is fine


def test_collect_random_rig_stores_each_trajectorys_poses(tmp_path: Path) -> None:
    kw = {"trajectories": 2, "views": 3, "size": 16, "workers": 1, "env_kwargs": {"max_steps": 4}}
    collect(CollectConfig(out=str(tmp_path / "r.h5"), rig="random", **kw), progress=False)
    collect(CollectConfig(out=str(tmp_path / "f.h5"), **kw), progress=False)
    with h5py.File(tmp_path / "r.h5") as r, h5py.File(tmp_path / "f.h5") as f:
        assert r.attrs["tpv_rig"] == "per-trajectory" and r.attrs["rig"] == "random"
        rigs = [rig_from_json(r[f"trajectories/traj_000{i}"].attrs["tpv_cameras"]) for i in (0, 1)]
        assert len(rigs[0]) == 3 and rigs[0] != rigs[1]  # each trajectory its own poses
        assert all(c not in default_tpv_rig() for c in rigs[0])
        for i in (0, 1):  # the same seed places the object and moves the arm as with the fixed rig
            a, b = r[f"trajectories/traj_000{i}"], f[f"trajectories/traj_000{i}"]
            np.testing.assert_array_equal(a["fpv"][:], b["fpv"][:])
            np.testing.assert_array_equal(a["state/object_position"][:], b["state/object_position"][:])
            assert not np.array_equal(a["tpv"][:], b["tpv"][:])
            views = a.attrs["tpv_view_matrices"]
            assert np.asarray(views).shape == (3, 16)
        config = json.loads(r.attrs["config"])
        assert config["rig"] == "random"


@pytest.mark.parametrize(
    ("flags", "says"),
    [
        (["--rig", "random", "--rig-param", "jitter=0.5"], "--rig-param jitter"),
        (["--rig", "random", "--rig-param", "pitch=10:30"], "--rig-param pitch"),
        (["--rig", "random", "--rig-param", "zoom=1:2"], "--rig-param zoom"),
        (["--rig", "random", "--rig-param", "pitch=low"], "--rig-param"),
        (["--rig", "random", "--rig-param", "pitch=-20:-60"], "--rig-param pitch"),
        (["--rig-param", "pitch=-60:-20"], "--rig-param"),
        (["--rig", "rnd"], "--rig"),
    ],
)
def test_bad_rig_flags_are_one_line(flags: list[str], says: str, tmp_path: Path) -> None:
    out = tmp_path / "x.h5"
    r = subprocess.run([sys.executable, "-m", "tpil.cli", "collect", "panda", "--out", str(out), *flags],
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert says in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []
