"""Alignment of FPV and TPV embeddings on the TEST split (paper section V-C), for models and run dirs."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from tpil import checkpoint as ckpt
from tpil.data.dataset import open_dataset
from tpil.data.samplers import FrameStore
from tpil.errors import TpilError
from tpil.metrics import alignment_error, cycle_error, kendall_tau
from tpil.models import load, model_device, resolve_device, to_images
from tpil.outputs import nearest_existing


@torch.no_grad()
def embed_frames(
    model: nn.Module, frames: np.ndarray, view: str, batch: int = 256, channels_last: bool = False
) -> np.ndarray:
    """uint8 (T, H, W, 3) -> h (T, h_dim) with the encoder of ``view`` ("fpv" / "tpv"), eval mode.
    ``channels_last``: feed NHWC tensors (for a model moved to that memory format: ~1.5x faster on CPU)."""
    was_training = model.training
    if was_training:  # toggling modules' modes costs more than an 8-frame batch's convolutions
        model.eval()
    out = []
    for i in range(0, len(frames), batch):
        x = to_images(frames[i : i + batch], channels_last=channels_last, device=model_device(model))
        out.append(model.embed(x, view).float().cpu().numpy())  # type: ignore[operator]
    if was_training:
        model.train()
    return np.concatenate(out)


def evaluate_model(
    model: nn.Module, store: FrameStore, metric: str = "euclidean", frames: int | None = None
) -> dict[str, Any]:
    """For every trajectory and TPV view: FPV frames as queries, that view's frames as references.

    :param frames: use only the first ``frames`` steps of every trajectory (L = frames); None: all.
    :return: means of alignment error, cycle error and Kendall's tau, plus per-view alignment errors.
    """
    per_view: dict[int, list[float]] = {}
    al, cy, kt = [], [], []
    for fpv, tpv in zip(store.fpv, store.tpv, strict=True):
        n = len(fpv) if frames is None else min(frames, len(fpv))
        h_f = embed_frames(model, fpv[:n], "fpv")
        for v in range(tpv.shape[0]):
            h_t = embed_frames(model, tpv[v, :n], "tpv")
            e = alignment_error(h_f, h_t, metric)
            al.append(e)
            cy.append(cycle_error(h_f, h_t, metric))
            kt.append(kendall_tau(h_f, h_t, metric))
            per_view.setdefault(v, []).append(e)
    return {
        "alignment_error": float(np.mean(al)),
        "alignment_error_std_over_trajectories_views": float(np.std(al)),
        "cycle_error": float(np.mean(cy)),
        "kendall_tau": float(np.mean(kt)),
        "per_view_alignment_error": {str(v): float(np.mean(x)) for v, x in per_view.items()},
        "trajectories": store.names,
        "metric": metric,
        "frames": frames,
    }


METRICS = ("euclidean", "cosine")
SPLITS = ("train", "test", "all")


@dataclass(frozen=True)
class EvaluateConfig:
    """``tpil evaluate``: alignment, cycle error and Kendall's tau of trained runs.

    :param runs: run directories.
    :param data: dataset (default: the one each run was trained on).
    :param metric: distance between embeddings: euclidean or cosine.
    :param frames: only the first N steps of each trajectory (default: all).
    :param split: test, train (to tell overfitting from not learning) or all (every trajectory: for a
        dataset recorded only for evaluation, such as one with unseen cameras).
    :param probes: also fit the linear probes and the permutation reconstructions (tpil.probes).
    :param off_path: also replay the test experts with the hand displaced 1-8 cm and report how the codes
        decay off the path and how often such frames pass the imitation gate (tpil.offpath; Panda and
        adapted envs that can place their hand, Meta-World among them).
    :param device: auto (CUDA when torch sees a GPU), cpu or cuda.
    :param out: folder for the results (default: each run's own folder): run ``R``'s result goes to
        ``OUT/NAME-OF-R/eval*.json``; for runs in a folder that is read-only to you."""

    runs: tuple[str, ...]
    data: str | None = None
    metric: str = "euclidean"
    frames: int | None = None
    split: str = "test"
    probes: bool = True
    off_path: bool = False
    device: str = "auto"
    out: str | None = None

    def __post_init__(self) -> None:
        resolve_device(self.device)  # an unknown device, or cuda without a GPU, is refused here
        if not self.runs:
            raise TpilError("runs: give at least one run directory")
        if self.metric not in METRICS:
            raise TpilError(f"--metric must be one of {', '.join(METRICS)}, got {self.metric!r}")
        if self.split not in SPLITS:
            raise TpilError(f"--split must be one of {', '.join(SPLITS)}, got {self.split!r}")
        if self.frames is not None and self.frames < 2:
            raise TpilError(f"--frames must be at least 2, got {self.frames}")


def run_dataset(run: str | Path, config: dict[str, Any]) -> str:
    """The dataset a run was trained on: its absolute path, else its path from the run directory."""
    d = config.get("data", {})
    candidates = [Path(d["path"])] if "path" in d else []
    if "path_from_run" in d:
        candidates.append(Path(run) / d["path_from_run"])
    for c in candidates:
        if c.exists():
            return str(c)
    where = " or ".join(str(c) for c in candidates) or "(none recorded)"
    raise TpilError(f"{Path(run) / ckpt.CONFIG}: its dataset {where} does not exist; pass --data")


def evaluate_run(
    run: str | Path,
    data: str | None = None,
    metric: str = "euclidean",
    frames: int | None = None,
    split: str = "test",
    probes: bool = False,
    device: str = "cpu",
    out: str | None = None,
    off_path: bool = False,
) -> dict[str, Any]:
    """Evaluate a run on the test split of its dataset (or ``data``); writes ``eval.json`` in the run
    (``eval-first<frames>.json`` when restricted to the first ``frames`` steps; ``eval-train.json`` for the
    train split, which tells overfitting from not learning at all), or under ``out`` (see
    :class:`EvaluateConfig`)."""
    if split not in SPLITS:
        raise TpilError(f"--split must be one of {', '.join(SPLITS)}, got {split!r}")
    model, config = load(run, resolve_device(device))
    path = data or run_dataset(run, config)
    with open_dataset(path) as ds:
        trained_on = config.get("data", {}).get("env_id")
        if trained_on and "import" not in (trained_on, ds.env_id) and ds.env_id != trained_on:
            raise TpilError(f"--data: {path} comes from {ds.env_id}, but {run} was trained on {trained_on} "
                            "data; evaluate it on data of its own environment")  # fmt: skip
        if ds.image_size != config["model"]["image_size"]:
            raise TpilError(
                f"{path}: images are {ds.image_size}x{ds.image_size} but {run} was trained on "
                f"{config['model']['image_size']}x{config['model']['image_size']}"
            )
        if split != "all" and not ds.split_names(split):
            raise TpilError(f"{path}: has no {split} split; use --split all for every trajectory")
        store = FrameStore.load(ds, split)
    if frames is not None and frames < 2:
        raise TpilError(f"--frames must be at least 2, got {frames}")
    result = evaluate_model(model, store, metric, frames)
    if probes:
        from tpil.probes import probe_model

        result["probes"] = probe_model(model, store)
    if off_path:
        from tpil.offpath import off_path_probe

        result["off_path"] = off_path_probe(model, path, embed_frames)
    result |= {"run": str(run), "data": str(path), "split": split, "model": config["model"]}
    target = result_path(run, data, split, frames, config)
    if out is not None:
        target = Path(out) / Path(run).resolve().name / target.name
        target.parent.mkdir(parents=True, exist_ok=True)
    ckpt.write_json(target, result)
    return result


def result_path(run: str | Path, data: str | None, split: str = "test", frames: int | None = None,
                config: dict[str, Any] | None = None) -> Path:  # fmt: skip
    """Where :func:`evaluate_run` writes its result: ``eval[-SPLIT][-firstN][-DATASET].json`` in the run,
    the dataset's name added when it is not the run's own (unseen cameras never overwrite the own eval)."""
    config = config if config is not None else ckpt.read_config(run)
    name = "eval" + ("" if split == "test" else f"-{split}") + ("" if frames is None else f"-first{frames}")
    if data is not None and not _same_file(data, run, config):
        name += f"-{Path(data).stem}"
    return Path(run) / f"{name}.json"


def _same_file(data: str, run: str | Path, config: dict[str, Any]) -> bool:
    """Whether ``data`` is the run's own dataset (False where that one is not on this machine)."""
    try:
        return Path(data).resolve() == Path(run_dataset(run, config)).resolve()
    except TpilError:
        return False


def format_table(rows: list[tuple[str, dict[str, Any]]]) -> str:
    head = f"{'run':<34}{'alignment':>10}{'cycle':>8}{'kendall':>9}"
    lines = [head, "-" * len(head)]
    for name, r in rows:
        lines.append(
            f"{name:<34}{r['alignment_error']:>10.4f}{r['cycle_error']:>8.3f}{r['kendall_tau']:>9.3f}"
        )
    return "\n".join(lines)


def format_probes(rows: list[tuple[str, dict[str, Any]]]) -> str:
    """The probes of :func:`evaluate_run` (``probes=True``): camera accuracy of ``v`` and ``h``, the camera's
    share of the variance of ``h``, time R^2
    of ``h`` and ``v``, and the permutation-reconstruction errors (pixel MSE)."""
    head = f"{'run':<34}{'v->cam':>8}{'h->cam':>8}{'h-share':>8}{'h->time':>9}{'v->time':>9}"
    head += f"{'recon':>9}{'v-swap':>9}{'t-swap':>9}"
    lines = [head, "-" * len(head)]
    for name, r in rows:
        p = r["probes"]
        cells = [p["v_to_camera_accuracy"], p["h_to_camera_accuracy"], p.get("h_camera_share", float("nan")),
                 p["h_to_time_r2"], p["v_to_time_r2"]]  # fmt: skip
        text = "".join(f"{c:>8.3f}" if i < 3 else f"{c:>9.3f}" for i, c in enumerate(cells))
        errs = "".join(
            f"{p[k]:>9.5f}" if k in p else f"{'-':>9}"
            for k in ("recon_mse", "view_swap_mse", "time_swap_mse")
        )
        lines.append(f"{name:<34}{text}{errs}")
    lines.append(f"camera chance level {rows[0][1]['probes']['camera_chance']:.3f}; nan: the model has no v"
                 if rows else "")  # fmt: skip
    return "\n".join(lines)


def format_off_path(rows: list[tuple[str, dict[str, Any]]]) -> str:
    """The off-path probe of each run: decay (ideal -1, with the ceiling a code ranking frames by their
    state distance to the path would reach) and false matches (ideal 0)."""
    lines = [f"{'run':<34}{'decay':>8}{'ceiling':>9}{'false matches':>15}   best cosine at 1 / 2 / 4 / 8 cm"]
    for name, r in rows:
        p = r.get("off_path")
        if p is None:
            lines.append(f"{name:<34}  (no off-path probe for this env)")
            continue
        cos = " / ".join(f"{v:.2f}" for v in p["best_cosine_by_displacement"].values())
        ceiling = "-" if p.get("decay_ceiling") is None else f"{p['decay_ceiling']:.3f}"
        false = "-" if p.get("false_match_rate") is None else f"{p['false_match_rate']:.3f}"
        lines.append(f"{name:<34}{p['decay_spearman']:>8.3f}{ceiling:>9}{false:>15}   {cos}")
        if p.get("far_runs_that_did_the_task"):
            lines.append(f"{'':<34}  ({p['far_runs_that_did_the_task']} displaced runs did the task: "
                         "left out of the false matches)")  # fmt: skip
    return "\n".join(lines)


def run_evaluate(cfg: EvaluateConfig) -> None:
    """``tpil evaluate``: every run's alignment (and probes) as one table."""
    for run in cfg.runs:  # where the results go must take them, before any work
        folder = nearest_existing(cfg.out or run)
        if folder.is_dir() and not os.access(folder, os.W_OK):
            where = f"--out {cfg.out}" if cfg.out else f"{run} (where its results go)"
            raise TpilError(f"{where}: cannot write there (read-only, or not yours); choose a folder with "
                            "--out")  # fmt: skip
    rows = [
        (
            run,
            evaluate_run(
                run,
                cfg.data,
                cfg.metric,
                cfg.frames,
                cfg.split,
                cfg.probes,
                cfg.device,
                cfg.out,
                cfg.off_path,
            ),
        )  # fmt: skip
        for run in cfg.runs
    ]
    print(format_table(rows))
    if cfg.probes:
        print(format_probes(rows))
    if cfg.off_path:
        print(format_off_path(rows))
    print(f"{cfg.split} split: alignment = mean |i - nn(i)| / L over trajectories and TPV views "
          "(lower is better)")  # fmt: skip
