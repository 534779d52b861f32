"""Generalisation tooling: the unseen Panda rig, evaluation on every trajectory, and the probes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from tpil.data.collect import CollectConfig, collect
from tpil.envs.cameras import rig_from_json
from tpil.envs.panda import default_tpv_rig, unseen_tpv_rig
from tpil.errors import TpilError
from tpil.probes import probe_codes


def test_unseen_rig_has_no_training_pose() -> None:
    train, unseen = default_tpv_rig(), unseen_tpv_rig()
    assert len(unseen) == len(train) == 9
    for cam in unseen:
        # every unseen camera differs from every training camera by 10+ degrees of yaw or pitch or 8+ cm
        nearest = min(
            max(abs((cam.yaw - t.yaw + 180) % 360 - 180) / 10, abs(cam.pitch - t.pitch) / 10,
                abs(cam.distance - t.distance) / 0.08)
            for t in train
        )  # fmt: skip
        assert nearest >= 1.0, cam
    # some lie outside the training ranges of yaw, pitch and distance
    assert min(c.yaw for c in unseen) < min(t.yaw for t in train)
    assert max(c.pitch for c in unseen) > max(t.pitch for t in train)
    assert min(c.pitch for c in unseen) < min(t.pitch for t in train)
    assert max(c.distance for c in unseen) > max(t.distance for t in train)


def test_collect_unseen_rig_stores_its_poses(tmp_path: Path) -> None:
    out = tmp_path / "unseen.h5"
    cfg = CollectConfig(trajectories=1, views=3, size=16, out=str(out), workers=1, rig="unseen",
                        env_kwargs={"max_steps": 4})  # fmt: skip
    collect(cfg, progress=False)
    with h5py.File(out) as f:
        assert f.attrs["rig"] == "unseen"
        assert rig_from_json(f.attrs["tpv_cameras"]) == unseen_tpv_rig()[:3]
    with pytest.raises(TpilError, match="--rig"):
        collect(CollectConfig(trajectories=1, views=3, size=16, out=str(tmp_path / "x.h5"), rig="bogus"))
    args = ["collect", "blockworld", "--rig", "unseen", "--out", str(tmp_path / "b.h5")]
    r = subprocess.run([sys.executable, "-m", "tpil.cli", *args], capture_output=True, text=True)
    assert r.returncode == 2 and "--rig" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "b.h5").exists()


def test_the_cameras_share_of_h_by_hand() -> None:
    from tpil.probes import camera_share

    # two instants seen by two cameras: the first apart (1, 0) and (0, 1), the second both (2, 0) -> (1, 0)
    h = np.array([[1.0, 0.0], [0.0, 1.0], [2.0, 0.0], [2.0, 0.0]])
    time, groups = np.array([0.0, 0.0, 0.5, 0.5]), np.zeros(4)
    # within the instants: 0.5 + 0.5 + 0 + 0; around the mean (0.75, 0.25): 0.125 + 1.125 + 0.125 + 0.125
    assert camera_share(h, time, groups) == pytest.approx(1.0 / 1.5)
    assert camera_share(h, time, np.array([0, 0, 1, 1])) == pytest.approx(1.0 / 1.5)  # other trajectory
    # one instant of three cameras (1, 0), (0, 1), (1, 0) and one of a single camera: 4/3 of the 1.5
    assert camera_share(h, np.zeros(4), np.array([0, 0, 0, 1])) == pytest.approx(8.0 / 9.0)
    assert camera_share(np.ones((4, 1)) * [[1.0], [1.0], [-1.0], [-1.0]], time, groups) == 0.0


def test_probes_find_a_planted_viewpoint_signal() -> None:
    rng = np.random.default_rng(0)
    n_traj, n_cam, n_t = 4, 5, 20
    cam = np.tile(np.repeat(np.arange(n_cam), n_t), n_traj)
    t = np.tile(np.linspace(0.0, 1.0, n_t), n_traj * n_cam)
    groups = np.repeat(np.arange(n_traj), n_cam * n_t)
    v = 2.0 * np.eye(n_cam)[cam] + 0.3 * rng.normal(size=(len(cam), n_cam))  # the camera, and noise
    h = np.c_[t, rng.normal(size=(len(cam), 3))]  # the time, and noise
    p = probe_codes(h, v, cam, t, groups)
    assert p["v_to_camera_accuracy"] > 0.95 and p["camera_chance"] == pytest.approx(0.2)
    assert p["h_to_camera_accuracy"] < 0.4  # near chance: h holds no camera
    assert p["h_to_time_r2"] > 0.95 and p["v_to_time_r2"] < 0.1
    # swapped roles: the probes say so
    q = probe_codes(v, h, cam, t, groups)
    assert q["h_to_camera_accuracy"] > 0.95 and q["v_to_camera_accuracy"] < 0.4


def test_evaluate_all_trajectories_with_probes(tiny_dataset: Path, tmp_path: Path) -> None:
    from tpil.evaluate import evaluate_run
    from tpil.train import TrainConfig, train

    run = tmp_path / "rep"
    train(TrainConfig(data=str(tiny_dataset), out=str(run), steps=2, k=4, xi=2, groups=2, h_groups=2,
                      h_views=2, width=4), progress=False)  # fmt: skip
    r = evaluate_run(run, split="all", probes=True)
    assert len(r["trajectories"]) == 5  # train and test
    p = r["probes"]
    assert p["camera_chance"] == pytest.approx(1 / 3)
    assert {"recon_mse", "view_swap_mse", "time_swap_mse"} <= set(p)
    assert json.loads((run / "eval-all.json").read_text())["probes"] == p


def test_device_cpu_and_auto_train_alike_here(tiny_dataset: Path, tmp_path: Path) -> None:
    import torch

    from tpil.train import TrainConfig, train

    if torch.cuda.is_available():
        pytest.skip("auto picks CUDA on this machine")
    runs = {}
    for device in ("cpu", "auto"):
        cfg = TrainConfig(data=str(tiny_dataset), out=str(tmp_path / device), steps=3, k=4, xi=2, groups=2,
                          h_groups=2, h_views=2, width=4, threads=1, device=device)  # fmt: skip
        train(cfg, progress=False)
        runs[device] = json.loads((tmp_path / device / "train_summary.json").read_text())
    assert runs["cpu"]["loss_history"] == runs["auto"]["loss_history"]
    assert runs["cpu"]["alignment_error"] == runs["auto"]["alignment_error"]


@pytest.mark.parametrize(
    "command", [["train", "--data", "d.h5", "--out", "r"], ["evaluate", "r"], ["imitate", "r"]]
)
def test_device_cuda_without_a_gpu_is_one_line(command: list[str], tmp_path: Path) -> None:
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    r = subprocess.run([sys.executable, "-m", "tpil.cli", *command, "--device", "cuda"], capture_output=True,
                       text=True, cwd=tmp_path)  # fmt: skip
    assert r.returncode == 2 and "--device cuda" in r.stderr and len(r.stderr.strip().splitlines()) == 1
