"""Representation training: the dual AE with the paper's losses, and the TCN baselines.

Defaults for what the paper leaves open are in :class:`TrainConfig`, each with its reason; the resolved
config is saved as ``config.json`` in the run directory.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from tpil import checkpoint as ckpt
from tpil import losses
from tpil.data.dataset import open_dataset
from tpil.data.samplers import Batch, FrameStore, MultiViewSampler
from tpil.errors import DatasetError, TpilError
from tpil.models import TCN, DualAutoEncoder, check_image_size, to_images
from tpil.models.dual_ae import V_DIMS
from tpil.outputs import prepare_output_dir

MODELS = ("dual-ae", "tcn-multi", "tcn-single")
PERMUTE_MODES = ("permute", "vmatch", "none")


class TrainingDiverged(TpilError):
    """A loss became NaN or infinite; the last good checkpoint is kept."""


@dataclass(frozen=True)
class TrainConfig:
    """``tpil train``. Paper-fixed values: h_dim 16, v_dim in {0, 4, 8, 12}, alpha = beta = 1, 7 conv +
    7 deconv layers. The rest is ours:

    :param data: dataset (.h5) with a train and a test split.
    :param out: run directory.
    :param model: ``dual-ae`` (ours), ``tcn-multi`` (one encoder for FPV and TPV, triplet loss) or
        ``tcn-single`` (FPV only: positives within ``pos_window``, negatives ``xi`` away).
    :param v_dim: viewpoint code size (dual-ae); 0 = no split, no permutation loss.
    :param h_dim: state code size (16 in every model of the paper).
    :param width: first-layer channels (16..128 through the stack): 460+ images/s on 2 cores.
    :param steps: optimizer steps.
    :param lr: Adam learning rate.
    :param groups: contrastive groups per step (one trajectory and TPV view each).
    :param k: timesteps per group; every other frame of the group at least ``xi`` away is a negative.
    :param xi: minimum distance of a negative in steps (10% of a full 50-step Panda episode).
    :param pos_window: single-view TCN positive window.
    :param h_groups: (trajectory, timestep) groups per step for the state permutation ``L_h``.
    :param h_views: TPVs per such group.
    :param tau: scale of the cosine in the critic (CMC's temperature 0.1 = scale 10).
    :param margin: triplet margin for TCN on unit-norm embeddings.
    :param alpha: weight of ``L_tc``. :param beta: weight of ``L_permute``.
    :param recon: include ``L_recon`` (Table II: off in "L_tc + L_permute").
    :param permute: ``permute`` (the paper's), ``vmatch`` (Table II ablation) or ``none``.
    :param pixel_scale: ``pixel`` (default): L_recon and L_permute per pixel value (MSE and RMSE);
        ``image``: the per-image sum of squared errors and L2 norm as the paper writes them. Measured on
        Panda 64x64: with ``image`` the recon term is ~500x L_tc and L_tc does not move in 600 steps
        (alignment 0.35, chance level); with ``pixel`` it learns (BENCHMARKS.md).
    :param shift: camera-jitter augmentation in pixels (0: off, the paper has none); see
        :class:`~tpil.data.samplers.MultiViewSampler`. Against overfitting few trajectories.
    :param seed: seeds the weights, the sampler and the permutations.
    :param eval_every: steps between test-split alignment evaluations (TensorBoard).
    :param ckpt_every: steps between checkpoints.
    :param precision: ``fp32`` or ``bf16`` (CPU autocast).
    :param channels_last: NHWC memory format for the convolutions.
    :param threads: torch threads (0: all cores).
    """

    data: str
    out: str
    model: str = "dual-ae"
    v_dim: int = 8
    h_dim: int = 16
    width: int = 16
    steps: int = 2000
    lr: float = 3e-4
    groups: int = 4
    k: int = 16
    xi: int = 5
    pos_window: int = 2
    h_groups: int = 4
    h_views: int = 4
    tau: float = 10.0
    margin: float = 0.2
    alpha: float = 1.0
    beta: float = 1.0
    recon: bool = True
    permute: str = "permute"
    pixel_scale: str = "pixel"
    shift: int = 0
    seed: int = 0
    eval_every: int = 250
    ckpt_every: int = 250
    precision: str = "fp32"
    channels_last: bool = False
    threads: int = 0

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


def build_model(cfg: TrainConfig, size: int) -> nn.Module:
    check_image_size(size)
    if cfg.model == "dual-ae":
        return DualAutoEncoder(size, cfg.h_dim, cfg.v_dim, cfg.width)
    return TCN(size, cfg.h_dim, cfg.width)


Objective = Callable[[nn.Module, Batch, TrainConfig, torch.Generator], tuple[torch.Tensor, dict[str, float]]]


def _group_negatives(h: torch.Tensor, g: int, k: int) -> torch.Tensor:
    """(G*K, D) -> (G*K, K, D): for every item, all items of its group."""
    hg = h.reshape(g, k, -1)  # (G, K, D)
    return hg[:, None, :, :].expand(g, k, k, hg.shape[-1]).reshape(g * k, k, -1)


def dual_ae_objective(
    model: nn.Module, b: Batch, cfg: TrainConfig, gen: torch.Generator
) -> tuple[torch.Tensor, dict[str, float]]:
    """``alpha * L_tc + beta * L_permute + L_recon`` (paper eq. 2), with the switches of Table II."""
    assert isinstance(model, DualAutoEncoder)
    g, k = b.fpv.shape[:2]
    cl = cfg.channels_last
    x_f, x_t = to_images(b.fpv, cl), to_images(b.tpv, cl)  # (G*K, 3, S, S) each
    per_pixel = cfg.pixel_scale == "pixel"
    need_decoder = cfg.recon or (cfg.permute == "permute" and model.v_dim > 0)
    h_f, v_f = model.encode(x_f, "fpv")
    h_t, v_t = model.encode(x_t, "tpv")
    mask = torch.from_numpy(b.neg_mask.reshape(g * k, k))
    l_tc_f = losses.time_contrastive(h_f, h_t, _group_negatives(h_t, g, k), cfg.tau, mask)
    l_tc_t = losses.time_contrastive(h_t, h_f, _group_negatives(h_f, g, k), cfg.tau, mask)
    l_match = losses.match(h_t, h_f)
    l_tc = l_tc_f + l_tc_t + l_match
    m = {"loss/tc_fpv": l_tc_f.item(), "loss/tc_tpv": l_tc_t.item(), "loss/match": l_match.item()}

    recons: list[torch.Tensor] = []
    targets: list[torch.Tensor] = []
    zero = h_f.sum() * 0.0
    l_perm = zero
    use_h = b.h_tpv.shape[0] > 0 and model.v_dim > 0 and cfg.permute != "none"
    if use_h:
        x_h = to_images(b.h_tpv, cl)
        h_h, v_h = model.encode(x_h, "tpv")
    if need_decoder:
        recons += [model.decode(h_f, v_f, "fpv"), model.decode(h_t, v_t, "tpv")]
        targets += [x_f, x_t]
    if model.v_dim > 0 and cfg.permute == "permute":
        perm_v = losses.derangement(g, k, gen)  # same TPV, other timestep
        r_v = model.decode(h_t, v_t[perm_v], "tpv")
        l_v = losses.permutation(r_v, x_t, per_pixel)
        g2, mv = b.h_tpv.shape[:2]
        perm_h = losses.derangement(g2, mv, gen)  # same timestep, other TPV
        r_h = model.decode(h_h[perm_h], v_h, "tpv")
        l_h = losses.permutation(r_h, x_h, per_pixel)
        l_perm = l_v + l_h
        recons += [r_v, r_h]
        targets += [x_t, x_h]
        m |= {"loss/permute_v": l_v.item(), "loss/permute_h": l_h.item()}
    elif model.v_dim > 0 and cfg.permute == "vmatch":
        views = torch.from_numpy(np.concatenate([np.repeat(b.view, k), b.h_view.reshape(-1)]))
        l_perm = losses.vmatch(torch.cat([v_t, v_h]), views)
        m["loss/vmatch"] = l_perm.item()
    if use_h and need_decoder:
        recons.append(model.decode(h_h, v_h, "tpv"))
        targets.append(x_h)
    l_recon = losses.reconstruction(torch.cat(recons), torch.cat(targets), per_pixel) if cfg.recon else zero
    total = cfg.alpha * l_tc + cfg.beta * l_perm + l_recon
    m |= {"loss/tc": l_tc.item(), "loss/permute": l_perm.item(), "loss/recon": l_recon.item()}
    m["loss/total"] = total.item()
    return total, m


def _all_pairs(mask: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """Flattened (anchor, other) indices of the True entries of a (G, K, K) mask."""
    g, k, _ = mask.shape
    gi, i, j = np.nonzero(mask)
    return torch.from_numpy(gi * k + i), torch.from_numpy(gi * k + j)


def tcn_multi_objective(
    model: nn.Module, b: Batch, cfg: TrainConfig, gen: torch.Generator
) -> tuple[torch.Tensor, dict[str, float]]:
    """Multi-view TCN: anchor one view at t, positive the other view at t, negative the anchor's view
    at least ``xi`` away; both directions (FPV and TPV anchors), all valid negatives of the group."""
    x = to_images(np.concatenate([b.fpv, b.tpv]), cfg.channels_last)
    h = model(x).h
    n = b.fpv.shape[0] * b.fpv.shape[1]
    h_f, h_t = h[:n], h[n:]
    a, o = _all_pairs(b.neg_mask)
    l_f = losses.triplet(h_f[a], h_t[a], h_f[o], cfg.margin)
    l_t = losses.triplet(h_t[a], h_f[a], h_t[o], cfg.margin)
    total = l_f + l_t
    return total, {"loss/triplet_fpv": l_f.item(), "loss/triplet_tpv": l_t.item(), "loss/total": total.item()}


def tcn_single_objective(
    model: nn.Module, b: Batch, cfg: TrainConfig, gen: torch.Generator
) -> tuple[torch.Tensor, dict[str, float]]:
    """Single-view TCN on FPV only: the positive is the anchor's pair partner (1..pos_window steps away),
    negatives the frames of the group at least ``xi`` away."""
    h = model(to_images(b.fpv, cfg.channels_last)).h
    a, o = _all_pairs(b.neg_mask)
    pos = a ^ 1  # timesteps come in (t, t + delta) pairs: items 2m and 2m + 1
    total = losses.triplet(h[a], h[pos], h[o], cfg.margin)
    return total, {"loss/triplet": total.item(), "loss/total": total.item()}


OBJECTIVES: dict[str, Objective] = {
    "dual-ae": dual_ae_objective,
    "tcn-multi": tcn_multi_objective,
    "tcn-single": tcn_single_objective,
}


def validate(cfg: TrainConfig) -> None:
    if cfg.model not in MODELS:
        raise TpilError(f"--model must be one of {', '.join(MODELS)}, got {cfg.model!r}")
    if cfg.v_dim not in V_DIMS:
        raise TpilError(f"--v-dim must be one of {V_DIMS}, got {cfg.v_dim}")
    if cfg.model != "dual-ae" and cfg.v_dim not in (0, 8):
        raise TpilError(f"--v-dim applies to --model dual-ae only (got {cfg.model} with --v-dim {cfg.v_dim})")
    if cfg.permute not in PERMUTE_MODES:
        raise TpilError(f"--permute must be one of {', '.join(PERMUTE_MODES)}, got {cfg.permute!r}")
    if cfg.pixel_scale not in ("image", "pixel"):
        raise TpilError(f"--pixel-scale must be image or pixel, got {cfg.pixel_scale!r}")
    if cfg.precision not in ("fp32", "bf16"):
        raise TpilError(f"--precision must be fp32 or bf16, got {cfg.precision!r}")
    for name in ("steps", "groups", "k", "xi", "h_views"):
        if getattr(cfg, name) < 1:
            raise TpilError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(cfg, name)}")
    if cfg.k % 2 or cfg.k < 2:
        raise TpilError(f"--k must be even and at least 2, got {cfg.k}")
    for name in ("width", "eval_every", "ckpt_every", "h_groups", "pos_window"):
        if getattr(cfg, name) < 1:
            raise TpilError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(cfg, name)}")
    for name in ("seed", "threads"):
        if getattr(cfg, name) < 0:
            raise TpilError(f"--{name} must be 0 or more, got {getattr(cfg, name)}")
    for name in ("lr", "tau"):
        if not (math.isfinite(getattr(cfg, name)) and getattr(cfg, name) > 0):
            raise TpilError(f"--{name} must be a positive number, got {getattr(cfg, name)}")
    for name in ("margin", "alpha", "beta"):
        if not (math.isfinite(getattr(cfg, name)) and getattr(cfg, name) >= 0):
            raise TpilError(f"--{name} must be a number >= 0, got {getattr(cfg, name)}")
    if cfg.shift < 0:
        raise TpilError(f"--shift must be 0 (off) or a positive number of pixels, got {cfg.shift}")


def uses_h_groups(cfg: TrainConfig) -> bool:
    return cfg.model == "dual-ae" and cfg.v_dim > 0 and cfg.permute != "none"


def autocast(cfg: TrainConfig) -> AbstractContextManager[Any]:
    if cfg.precision == "bf16":
        return torch.autocast("cpu", dtype=torch.bfloat16)
    return nullcontext()


def seed_everything(seed: int) -> torch.Generator:
    torch.manual_seed(seed)
    return torch.Generator().manual_seed(seed)


def prepare_run(cfg: TrainConfig, resume: bool, overwrite: bool) -> Path:
    run = Path(cfg.out)
    if resume:
        saved = ckpt.read_config(run)
        if not (run / ckpt.TRAINER).exists():
            raise TpilError(f"{run}: has no {ckpt.TRAINER} to resume from")
        old = TrainConfig.from_dict(saved["train"])
        changed = [
            f.name
            for f in fields(cfg)
            if f.name not in ("steps", "out") and getattr(old, f.name) != getattr(cfg, f.name)
        ]
        if changed:
            raise TpilError(
                f"--resume: {run} was trained with other settings ({', '.join(changed)}); "
                "drop them or use a new --out"
            )
        return run
    if run.is_dir() and any(run.iterdir()) and not overwrite:
        raise TpilError(f"--out: {run} is not empty; pass --overwrite to replace it or --resume to continue")
    return prepare_output_dir(run, "train", inputs=[cfg.data], overwrite=overwrite)


def train(
    cfg: TrainConfig, resume: bool = False, overwrite: bool = False, progress: bool = True
) -> dict[str, Any]:
    """Train one representation; returns the final test-split evaluation summary."""
    from tpil.evaluate import evaluate_model

    validate(cfg)
    with open_dataset(cfg.data) as ds:
        size = ds.image_size
        if not ds.split_names("test"):
            raise DatasetError(f"{cfg.data}: has no test split; re-collect with --test-fraction > 0")
        train_store = FrameStore.load(ds, "train")
        test_store = FrameStore.load(ds, "test")
        data_info = {"path": str(cfg.data), "env_id": ds.env_id, "image_size": size}
    if cfg.model != "tcn-single" and train_store.num_views < 1:
        raise DatasetError(f"{cfg.data}: --model {cfg.model} needs TPV views; the data has none")
    if uses_h_groups(cfg) and train_store.num_views < 2:
        raise DatasetError(
            f"{cfg.data}: --model dual-ae with --v-dim {cfg.v_dim} needs at least 2 TPV views for the state "
            f"permutation; the data has {train_store.num_views} (use --v-dim 0 or more views)"
        )
    check_image_size(size)
    run = prepare_run(cfg, resume, overwrite)
    torch.set_num_threads(cfg.threads or os.cpu_count() or 1)
    gen = seed_everything(cfg.seed)
    model = build_model(cfg, size)
    if cfg.channels_last:
        model = model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    h_views = min(cfg.h_views, train_store.num_views)
    sampler = MultiViewSampler(
        train_store,
        groups=cfg.groups,
        k=cfg.k,
        xi=cfg.xi,
        pos_window=cfg.pos_window,
        h_groups=cfg.h_groups if uses_h_groups(cfg) else 0,
        h_views=max(2, h_views),
        seed=cfg.seed,
        shift=cfg.shift,
    )
    start = 0
    history: list[dict[str, Any]] = []
    loss_history: list[float] = []  # loss/total of every step, kept across resumes
    if resume:
        ckpt.load_weights(run, model)
        meta = ckpt.load_trainer(run, optimizer, gen)
        sampler.set_state(meta["sampler"])
        start = int(meta["step"])
        history = list(meta.get("history", []))
        loss_history = [float(x) for x in meta.get("loss_history", [])]
    config = {
        "train": asdict(cfg),
        "data": data_info,
        "model": {
            "name": cfg.model,
            "h_dim": cfg.h_dim,
            "v_dim": cfg.v_dim if cfg.model == "dual-ae" else 0,
            "width": cfg.width,
            "image_size": size,
        },
    }
    ckpt.write_json(run / ckpt.CONFIG, config)

    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(run / "tb"), purge_step=start if resume else None)
    objective = OBJECTIVES[cfg.model]
    good_step = start

    def save(step: int) -> None:
        ckpt.save_weights(run, model)
        ckpt.save_trainer(
            run,
            optimizer,
            gen,
            {"step": step, "sampler": sampler.state(), "history": history, "loss_history": loss_history},
        )

    bar = tqdm(
        range(start, cfg.steps),
        desc=f"train {cfg.model}",
        unit="step",
        disable=not progress,
        initial=start,
        total=cfg.steps,
    )
    t0, n_images = time.perf_counter(), 0
    try:
        for step in bar:
            batch = sampler.sample()
            model.train()
            with autocast(cfg):
                loss, metrics = objective(model, batch, cfg, gen)
            bad = [k for k, v in metrics.items() if not math.isfinite(v)] or ["loss/total"]
            if not torch.isfinite(loss) or not all(math.isfinite(v) for v in metrics.values()):
                raise TrainingDiverged(
                    f"{bad[0]} is {metrics.get(bad[0], float(loss))} at step {step}; stopped, the last good "
                    f"checkpoint (step {good_step}) is kept in {run}. Lower --lr or use --precision fp32"
                )
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            loss_history.append(metrics["loss/total"])
            n_images += (
                batch.fpv.shape[0] * batch.fpv.shape[1] * 2 + batch.h_tpv.shape[0] * batch.h_tpv.shape[1]
            )
            done = step + 1
            if done % 10 == 0 or done == cfg.steps:
                for key, val in metrics.items():
                    writer.add_scalar(key, val, done)
                writer.add_scalar("speed/images_per_s", n_images / (time.perf_counter() - t0), done)
                bar.set_postfix(loss=f"{metrics['loss/total']:.3g}")
            if done % cfg.eval_every == 0 or done == cfg.steps:
                ev = evaluate_model(model, test_store)
                writer.add_scalar("eval/alignment_error", ev["alignment_error"], done)
                writer.add_scalar("eval/cycle_error", ev["cycle_error"], done)
                writer.add_scalar("eval/kendall_tau", ev["kendall_tau"], done)
                history.append({"step": done, "alignment_error": ev["alignment_error"]})
            if done % cfg.ckpt_every == 0 or done == cfg.steps:
                save(done)
                good_step = done
    finally:
        bar.close()
        writer.close()
    final = evaluate_model(model, test_store)
    final["steps"] = cfg.steps
    final["train_seconds"] = time.perf_counter() - t0
    ckpt.write_json(run / "train_summary.json", {**final, "history": history, "loss_history": loss_history})
    return final
