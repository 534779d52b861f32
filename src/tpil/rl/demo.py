"""The demonstration side of imitation: a run's frozen encoders, the demonstration's codes, the
calibrated threshold ``xi_r`` and the reward built from them."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from gymnasium import spaces

from tpil.data.dataset import open_dataset
from tpil.errors import TpilError
from tpil.evaluate import embed_frames, run_dataset
from tpil.models import load, resolve_device
from tpil.rl.config import ImitateConfig
from tpil.rl.registry import THRESHOLDED
from tpil.rl.rewards import Reward, build_reward, cosine, cosine_matrix, unit


class Encoders:
    """The frozen encoders of a run, batched, eval mode, no_grad, in the channels-last memory format
    (faster on oneDNN's CPU kernels, the same codes to 1e-5: docs/history.md, "Imitation speed")."""

    def __init__(self, run: str, device: str = "cpu") -> None:
        self.run = run
        model, self.config = load(run, resolve_device(device))
        self.model = model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        self.size = int(self.config["model"]["image_size"])
        self.h_dim = int(self.config["model"]["h_dim"])

    def fpv(self, frames: np.ndarray) -> np.ndarray:
        return embed_frames(self.model, frames, "fpv", channels_last=True).astype(np.float32)

    def tpv(self, frames: np.ndarray) -> np.ndarray:
        return embed_frames(self.model, frames, "tpv", channels_last=True).astype(np.float32)


class WorkerEncoder:
    """A run's frozen FPV encoder inside an env worker process (``--encode workers``): one torch thread,
    inference mode; frames (N, H, W, 3) uint8 -> codes (N, D), and ``space``, the Box of one code."""

    def __init__(self, run: str) -> None:
        torch.set_num_threads(1)  # the workers share the cores
        self.encoders = Encoders(run)
        self.space = spaces.Box(-np.inf, np.inf, (self.encoders.h_dim,), dtype=np.float32)

    def __call__(self, frames: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return self.encoders.fpv(np.asarray(frames))


def run_env_id(enc: Encoders, data: str | None = None) -> str:
    """The env a run's demonstration comes from: its training data's (or ``data``'s, where the run does
    not record one)."""
    env_id = enc.config["data"].get("env_id")
    if env_id is None:
        with open_dataset(data or run_dataset(enc.run, enc.config)) as ds:
            env_id = ds.env_id
    return str(env_id)


def load_demo(
    enc: Encoders,
    demo: str,
    demo_traj: str | None,
    demo_view: str | int = "0",
    data: str | None = None,
    stride: int = 1,
) -> dict[str, Any]:
    """The demonstration's state codes and the held-out expert runs used to calibrate xi_r, from the run's
    dataset (or ``data``, which must come from the same env). ``demo_view`` ``all`` averages the unit
    codes of every TPV camera per timestep (the frames kept for figures are camera 0's). ``stride`` K > 1
    (``--action-repeat K``): every recording is taken at every K-th frame and its last (:func:`strided`),
    the frames an agent whose action drives K env steps sees."""
    run_env = enc.config["data"].get("env_id")
    data = data or run_dataset(enc.run, enc.config)
    with open_dataset(data) as ds:
        if ds.env_id == "import":
            raise TpilError(
                f"{data}: was imported from recordings and has no environment to act in; imitation and "
                "reward-check need one (train, evaluate and figures work on imported data)"
            )
        if run_env is not None and ds.env_id != run_env:
            raise TpilError(f"--data: {data} comes from {ds.env_id}, the run was trained on {run_env}")
        test = ds.split_names("test")
        if not test:
            raise TpilError(f"{data}: has no test split to take a demonstration from")
        name = demo_traj or test[0]
        if name not in test:
            where = "in the train split of" if name in ds.split_names("train") else "not a trajectory of"
            raise TpilError(f"--demo-traj: {name} is {where} {data}; pick a test one: {', '.join(test)}")
        traj = ds[name]
        if len(traj.fpv) < 2:
            raise TpilError(f"--demo-traj: {name} of {data} has {len(traj.fpv)} frame(s); a demonstration "
                            "needs at least 2: pick another")  # fmt: skip
        keep = strided(len(traj.fpv), stride)  # at least its first and last frames
        if demo == "tpv":
            frames, demo_h = _tpv_demo(enc, traj, str(demo_view), data, keep)
        else:
            frames = np.asarray(traj.fpv)[keep]
            demo_h = enc.fpv(frames)
        others = [np.asarray(ds[n].fpv) for n in test if n != name] or [np.asarray(traj.fpv)]
        others = [f[strided(len(f), stride)] for f in others]
        env_id = ds.env_id
        fpv, success = np.asarray(traj.fpv)[keep], first_success(traj)
    success_frame = None if success is None else int(np.searchsorted(keep, success))
    return {"name": name, "h": demo_h, "frames": frames, "held_out_fpv": others, "env_id": env_id,
            "fpv": fpv, "success_frame": success_frame}  # fmt: skip


def strided(n: int, k: int) -> np.ndarray:
    """The frame indices of an ``n``-frame recording an agent acting every ``k`` env steps would see:
    0, k, 2k, ... and the last one (where the recording, and its success, ends)."""
    keep = np.arange(0, n, max(1, k))
    return keep if n == 0 or keep[-1] == n - 1 else np.append(keep, n - 1)


def first_success(traj: Any) -> int | None:
    """The index of a trajectory's first frame whose state is a success (None where it records none)."""
    try:
        hit = np.flatnonzero(np.asarray(traj.state("is_success"), dtype=bool))
    except TpilError:  # a trajectory without the per-frame success (imported recordings)
        return None
    return int(hit[0]) if len(hit) else None


def _tpv_demo(
    enc: Encoders, traj: Any, view: str, data: str, keep: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(frames, codes) of a third-person demonstration's frames ``keep`` from one camera, or every camera's
    unit codes averaged per timestep (``all``)."""
    if view == "all":
        if traj.num_views < 2:
            raise TpilError(f"--demo-view all: {data} has {traj.num_views} TPV view; give a camera index (0)")
        codes = np.stack([unit(enc.tpv(np.asarray(traj.tpv[v])[keep])) for v in range(traj.num_views)])
        return np.asarray(traj.tpv[0])[keep], codes.mean(axis=0).astype(np.float32)
    v = int(view)
    if not 0 <= v < traj.num_views:
        raise TpilError(f"--demo-view must be in [0, {traj.num_views - 1}] or all, got {v}")
    frames = np.asarray(traj.tpv[v])[keep]
    return frames, enc.tpv(frames)


def calibrate_xi(enc: Encoders, demo_h: np.ndarray, held_out_fpv: list[np.ndarray], quantile: float) -> float:
    """``xi_r`` = the ``quantile`` of cos(h^F_t of a held-out expert run, h^E_t) over runs and timesteps:
    the same procedure for every model, so each gets the threshold at which an expert scores alike."""
    cos = []
    for frames in held_out_fpv:
        h = enc.fpv(frames)
        t = np.minimum(np.arange(len(h)), len(demo_h) - 1)
        cos.append(cosine(h, demo_h[t]))
    return float(np.quantile(np.concatenate(cos), quantile))


def calibrate_frame_gates(enc: Encoders, demo_h: np.ndarray, held_out_fpv: list[np.ndarray], quantile: float
                          ) -> np.ndarray:  # fmt: skip
    """One gate per demonstration frame ``j``: the ``quantile`` over held-out expert runs of each run's best
    cosine to frame ``j`` (its frame that looks most like it, wherever it is in the run). Where the two
    views look alike less (the wrist camera at the cube, say) the gate is lower, so an expert's path keeps
    the ordered reward's pointer; where every expert looks alike it is higher."""
    best = np.stack([cosine_matrix(enc.fpv(frames), demo_h).max(axis=0) for frames in held_out_fpv])
    return np.asarray(np.quantile(best, quantile, axis=0), dtype=np.float64)


def reward_of(cfg: ImitateConfig, enc: Encoders, demo: dict[str, Any]) -> tuple[Reward | None, float | None]:
    """The reward of ``cfg`` for this demonstration, and its threshold xi_r (None for unthresholded ones)."""
    xi_r = None
    if cfg.reward in THRESHOLDED:
        xi_r = cfg.xi_r
        if xi_r is None:
            assert cfg.xi_quantile != "auto", "imitate() resolves the auto gate to each quantile it tries"
            xi_r = calibrate_xi(enc, demo["h"], demo["held_out_fpv"], float(cfg.xi_quantile))
    assert cfg.reward is not None  # the preset resolved it
    gates = frame_gates(cfg, enc, demo)
    return build_reward(cfg, demo["h"], xi_r, gates), xi_r


def frame_gates(
    cfg: Any, enc: Encoders, demo: dict[str, Any], reward: str | None = None
) -> np.ndarray | None:
    """``--gate per-frame`` of the ordered reward: each demonstration frame's gate (None otherwise).
    ``reward``: the reward the gates are for (default ``cfg.reward``; the reward check scores several)."""
    if (reward or cfg.reward) != "ordered" or cfg.gate != "per-frame":
        return None
    return calibrate_frame_gates(enc, demo["h"], demo["held_out_fpv"], float(cfg.xi_quantile))
