"""Figures of a trained representation: t-SNE of ``h`` (the paper's Fig. 4), permutation reconstructions
(Fig. 6), the alignment picture and the training curves.

Each ``plot_*`` function writes one PNG and returns facts about what it drew (point counts, the pixel
differences of swapped panels, ...), which the tests check and the report prints.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from tpil.data.samplers import FrameStore
from tpil.evaluate import embed_frames
from tpil.models import model_device, to_images
from tpil.viz.common import pyplot, save_figure


def tsne_codes(
    model: nn.Module, store: FrameStore, max_views: int = 3, seed: int = 0
) -> dict[str, np.ndarray]:
    """2-d t-SNE of the test codes ``h``: every FPV frame and the frames of the first ``max_views`` TPVs
    of every trajectory, with each point's normalised timestep and whether it is FPV."""
    from sklearn.manifold import TSNE

    codes, time, is_fpv = [], [], []
    for fpv, tpv in zip(store.fpv, store.tpv, strict=True):
        t = np.arange(len(fpv)) / max(len(fpv) - 1, 1)
        codes.append(embed_frames(model, fpv, "fpv"))
        time.append(t)
        is_fpv.append(np.ones(len(fpv), bool))
        for v in range(min(max_views, tpv.shape[0])):
            codes.append(embed_frames(model, tpv[v], "tpv"))
            time.append(t)
            is_fpv.append(np.zeros(len(fpv), bool))
    h = np.concatenate(codes)
    xy = TSNE(2, perplexity=float(min(30, len(h) - 1)), init="pca", random_state=seed).fit_transform(h)
    return {"xy": xy, "time": np.concatenate(time), "is_fpv": np.concatenate(is_fpv)}


def plot_tsne(models: dict[str, nn.Module], store: FrameStore, path: str | os.PathLike[str],
              max_views: int = 3) -> dict[str, Any]:  # fmt: skip
    """One panel per model: FPV codes as squares, TPV codes as dots, red (first frame) to blue (last)."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(models), figsize=(4.6 * len(models), 4.2), squeeze=False)
    facts: dict[str, Any] = {"points": {}}
    for ax, (name, model) in zip(axes[0], models.items(), strict=True):
        d = tsne_codes(model, store, max_views)
        for fpv, marker, size in ((False, "o", 9), (True, "s", 16)):
            m = d["is_fpv"] == fpv
            ax.scatter(d["xy"][m, 0], d["xy"][m, 1], c=d["time"][m], cmap="RdYlBu", vmin=0, vmax=1, s=size,
                       marker=marker, edgecolors="none", label="FPV" if fpv else "TPV")  # fmt: skip
        ax.set_title(f"{name}: h on the test split")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.legend(fontsize=8, loc="best")
        facts["points"][name] = int(sum(len(c.get_offsets()) for c in ax.collections))
    fig.tight_layout()
    facts["path"] = str(save_figure(fig, path))
    return facts


@torch.no_grad()
def permutation_panels(model: nn.Module, store: FrameStore, n_steps: int = 2, n_views: int = 3
                       ) -> dict[str, np.ndarray]:  # fmt: skip
    """For ``n_steps`` timesteps x ``n_views`` TPVs of the first test trajectory: the input, the plain
    reconstruction, the reconstruction with ``v`` of the next view (same timestep) and with ``h`` of the
    other timestep (same view). uint8 (n_steps * n_views, S, S, 3) each."""
    tpv = store.tpv[0]
    views = list(range(min(n_views, tpv.shape[0])))
    length = tpv.shape[1]
    steps = [length // 4, (3 * length) // 4][:n_steps]
    dev = model_device(model)
    was = model.training
    model.eval()
    out: dict[str, list[np.ndarray]] = {"input": [], "recon": [], "v_swapped": [], "h_swapped": []}

    def img(x: torch.Tensor) -> np.ndarray:
        return (x.clamp(0, 1).permute(0, 2, 3, 1).cpu().numpy() * 255).round().astype(np.uint8)[0]

    def code(c: int, t: int) -> tuple[torch.Tensor, torch.Tensor]:
        h, v = model.encode(to_images(tpv[c, t : t + 1], device=dev), "tpv")  # type: ignore[operator]
        return h, v

    decode: Any = model.decode
    for i, t in enumerate(steps):
        for c in views:
            h, v = code(c, t)
            v_other = code(views[(c + 1) % len(views)], t)[1]  # another camera, same timestep
            h_other = code(c, steps[(i + 1) % len(steps)])[0]  # same camera, another timestep
            out["input"].append(tpv[c, t])
            out["recon"].append(img(decode(h, v, "tpv")))
            out["v_swapped"].append(img(decode(h, v_other, "tpv")))
            out["h_swapped"].append(img(decode(h_other, v, "tpv")))
    model.train(was)
    return {k: np.stack(v) for k, v in out.items()}


def plot_permutations(model: nn.Module, store: FrameStore, path: str | os.PathLike[str]) -> dict[str, Any]:
    """The paper's Fig. 6: rows are (timestep, view); columns input, reconstruction, ``v`` from the next
    view, ``h`` from the other timestep."""
    p = permutation_panels(model, store)
    plt = pyplot()
    cols = ("input", "recon", "v_swapped", "h_swapped")
    titles = ("input", "decode(h, v)", "v of the next view", "h of the other timestep")
    n = len(p["input"])
    fig, axes = plt.subplots(n, 4, figsize=(6.4, 1.65 * n), squeeze=False)
    for r in range(n):
        for c, key in enumerate(cols):
            axes[r, c].imshow(p[key][r])
            axes[r, c].axis("off")
            if r == 0:
                axes[r, c].set_title(titles[c], fontsize=8)
    fig.tight_layout()

    def mad(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.abs(a.astype(float) - b.astype(float)).mean())

    diff = {k: mad(p[k], p["recon"]) for k in ("v_swapped", "h_swapped")}
    return {"path": str(save_figure(fig, path)), "rows": n, "mean_abs_diff_from_recon": diff,
            "recon_mean_abs_error": mad(p["recon"], p["input"])}  # fmt: skip


def plot_alignment(
    model: nn.Module, store: FrameStore, path: str | os.PathLike[str], traj: int = 0, view: int = 0
) -> dict[str, Any]:
    """The FPV x TPV distance matrix of one test trajectory and view in ``h``, each FPV frame's nearest TPV
    frame marked, beside the diagonal a perfect alignment would follow."""
    h_f = embed_frames(model, store.fpv[traj], "fpv")
    h_t = embed_frames(model, store.tpv[traj][view], "tpv")
    dist = np.linalg.norm(h_f[:, None, :] - h_t[None, :, :], axis=-1)
    nearest = dist.argmin(axis=1)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4.4, 4.0))
    im = ax.imshow(dist, cmap="viridis", origin="upper")
    n = len(h_f)
    ax.plot(nearest, np.arange(n), "r.", ms=6, label="nearest TPV frame")
    ax.plot([0, n - 1], [0, n - 1], "w--", lw=0.8, label="diagonal")
    ax.set_xlabel(f"TPV frame (view {view})")
    ax.set_ylabel("FPV frame")
    ax.set_title(f"{store.names[traj]}: |h_FPV - h_TPV|", fontsize=9)
    ax.legend(fontsize=7, loc="lower left")
    fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    err = float(np.mean(np.abs(nearest - np.arange(n))) / n)
    return {"path": str(save_figure(fig, path)), "nearest": nearest.tolist(), "alignment_error": err}


def read_scalars(tb_dir: str | os.PathLike[str]) -> dict[str, list[tuple[int, float]]]:
    """Every scalar of a TensorBoard log directory: ``{tag: [(step, value), ...]}`` (the last run wins on
    a step logged twice, as after a resume)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out: dict[str, dict[int, float]] = {}
    for events in sorted(Path(tb_dir).rglob("events.out.tfevents.*")):
        acc = EventAccumulator(str(events), size_guidance={"scalars": 0})
        acc.Reload()
        for tag in acc.Tags().get("scalars", []):
            for e in acc.Scalars(tag):
                out.setdefault(tag, {})[int(e.step)] = float(e.value)
    return {tag: sorted(v.items()) for tag, v in out.items()}


def plot_training_curves(run: str | os.PathLike[str], path: str | os.PathLike[str]) -> dict[str, Any]:
    """Every loss term of a training run and its periodic test alignment, from its TensorBoard logs."""
    scalars = read_scalars(Path(run) / "tb")
    losses = sorted(t for t in scalars if t.startswith("loss/"))
    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9.0, 3.4))
    for tag in losses:
        steps, vals = zip(*scalars[tag], strict=True)
        ax1.plot(steps, vals, label=tag.removeprefix("loss/"), lw=1)
    ax1.set_yscale("log")
    ax1.set_xlabel("step")
    ax1.set_title("loss terms", fontsize=9)
    ax1.legend(fontsize=7, ncol=2)
    if "eval/alignment_error" in scalars:
        steps, vals = zip(*scalars["eval/alignment_error"], strict=True)
        ax2.plot(steps, vals, "o-")
    ax2.set_xlabel("step")
    ax2.set_title("test alignment error", fontsize=9)
    fig.tight_layout()
    return {
        "path": str(save_figure(fig, path)),
        "curves": losses + ["eval/alignment_error"] * ("eval/alignment_error" in scalars),
    }
