"""The training objectives, one function per model: ``(model, batch, cfg, generator) -> (loss, metrics)``.

They are pure functions of the batch (the sampler states the positives and negatives) and the loss
functions of :mod:`tpil.losses`; the trainer owns the loop, the optimiser, logging and checkpoints.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch import nn

from tpil import losses
from tpil.data.samplers import Batch
from tpil.models import DualAutoEncoder, model_device, to_images
from tpil.train.adversary import CameraAdversary
from tpil.train.config import TrainConfig

Objective = Callable[
    [nn.Module, Batch, TrainConfig, torch.Generator, CameraAdversary | None],
    tuple[torch.Tensor, dict[str, float]],
]


def _group_negatives(h: torch.Tensor, g: int, k: int) -> torch.Tensor:
    """(G*K, D) -> (G*K, K, D): for every item, all items of its group."""
    hg = h.reshape(g, k, -1)  # (G, K, D)
    return hg[:, None, :, :].expand(g, k, k, hg.shape[-1]).reshape(g * k, k, -1)


def dual_ae_objective(
    model: nn.Module,
    b: Batch,
    cfg: TrainConfig,
    gen: torch.Generator,
    adversary: CameraAdversary | None = None,
) -> tuple[torch.Tensor, dict[str, float]]:
    """``alpha * L_tc + beta * L_permute + L_recon`` (paper eq. 2), with the switches of Table II, plus
    ``--view-match`` and the ``adversary``'s camera loss on the TPV state codes where they are on."""
    assert isinstance(model, DualAutoEncoder)
    g, k = b.fpv.shape[:2]
    cl, dev = cfg.nhwc, model_device(model)
    x_f, x_t = to_images(b.fpv, cl, dev), to_images(b.tpv, cl, dev)  # (G*K, 3, S, S) each
    per_pixel = cfg.pixel_scale == "pixel"
    need_decoder = cfg.recon or (cfg.permute == "permute" and model.v_dim > 0)
    h_f, v_f = model.encode(x_f, "fpv")
    h_t, v_t = model.encode(x_t, "tpv")
    mask = torch.from_numpy(b.neg_mask.reshape(g * k, k)).to(dev)
    neg_t, neg_f = _group_negatives(h_t, g, k), _group_negatives(h_f, g, k)
    m: dict[str, float] = {}
    weights = None
    if b.hard_mask is not None:
        neg_t, neg_f, mask, weights = _hard_negatives(model, b, cfg, (h_f, neg_t, neg_f, mask), m)
    l_tc_f = losses.time_contrastive(h_f, h_t, neg_t, cfg.tau, mask, weights)
    l_tc_t = losses.time_contrastive(h_t, h_f, neg_f, cfg.tau, mask, weights)
    l_match = losses.match(h_t, h_f)
    l_tc = l_tc_f + l_tc_t + l_match
    m |= {"loss/tc_fpv": l_tc_f.item(), "loss/tc_tpv": l_tc_t.item(), "loss/match": l_match.item()}

    recons: list[torch.Tensor] = []
    targets: list[torch.Tensor] = []
    zero = h_f.sum() * 0.0
    l_perm = zero
    use_h = b.h_tpv.shape[0] > 0 and model.v_dim > 0 and cfg.permute != "none"
    if use_h:
        x_h = to_images(b.h_tpv, cl, dev)
        h_h, v_h = model.encode(x_h, "tpv")
    if need_decoder:
        recons += [model.decode(h_f, v_f, "fpv"), model.decode(h_t, v_t, "tpv")]
        targets += [x_f, x_t]
    if model.v_dim > 0 and cfg.permute != "none":
        l_perm = _permute(model, b, cfg, gen, (x_t, h_t, v_t), (x_h, h_h, v_h), recons, targets, m)
    if use_h and need_decoder:
        recons.append(model.decode(h_h, v_h, "tpv"))
        targets.append(x_h)
    l_recon = losses.reconstruction(torch.cat(recons), torch.cat(targets), per_pixel) if cfg.recon else zero
    total = cfg.alpha * l_tc + cfg.beta * l_perm + l_recon
    if use_h and cfg.view_match:
        total = total + _view_match(cfg, b, h_h, m)
    if adversary is not None:
        codes, cams = [h_t], [np.repeat(b.view, k)]
        if use_h:
            codes, cams = codes + [h_h], cams + [b.h_view.reshape(-1)]
        total = total + _camera_adv(adversary, torch.cat(codes), np.concatenate(cams), m)
    m |= {"loss/tc": l_tc.item(), "loss/permute": l_perm.item(), "loss/recon": l_recon.item()}
    m["loss/total"] = total.item()
    return total, m


def _hard_negatives(model: DualAutoEncoder, b: Batch, cfg: TrainConfig,
                    codes: tuple[torch.Tensor, ...], m: dict[str, float]
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]:  # fmt: skip
    """One more negative per item: its off-path sibling's frame of the other modality at the same
    timestep, where ``b.hard_mask`` counts it, weighted ``cfg.hard_weight``. ``codes``: the FPV codes and
    the group negatives and mask so far; returns the negatives of each modality, the mask and weights."""
    assert b.hard_fpv is not None and b.hard_tpv is not None and b.hard_mask is not None
    h_f, neg_t, neg_f, mask = codes
    g, k = b.fpv.shape[:2]
    cl, dev = cfg.nhwc, model_device(model)
    with torch.no_grad():  # negatives are under stop-gradient: no graph to keep
        hard_f, _ = model.encode(to_images(b.hard_fpv, cl, dev), "fpv")
        hard_t, _ = model.encode(to_images(b.hard_tpv, cl, dev), "tpv")
    hard_mask = torch.from_numpy(b.hard_mask.reshape(g * k, 1)).to(dev)
    m["hard/share"] = float(b.hard_mask.mean())
    if b.hard_mask.any():
        sel = hard_mask[:, 0]
        m["hard/cos_fpv"] = float(torch.cosine_similarity(h_f[sel].detach(), hard_t[sel]).mean())
    weights = None
    if cfg.hard_weight != 1.0:
        weights = torch.ones(k + 1, device=dev)
        weights[k] = cfg.hard_weight
    return (torch.cat([neg_t, hard_t[:, None]], 1), torch.cat([neg_f, hard_f[:, None]], 1),
            torch.cat([mask, hard_mask], 1), weights)  # fmt: skip


def _permute(
    model: DualAutoEncoder,
    b: Batch,
    cfg: TrainConfig,
    gen: torch.Generator,
    tpv: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
    views: tuple[torch.Tensor, torch.Tensor, torch.Tensor],
    recons: list[torch.Tensor],
    targets: list[torch.Tensor],
    m: dict[str, float],
) -> torch.Tensor:
    """``L_permute`` (``permute``: decode swapped codes, their images appended to ``recons`` and
    ``targets`` for ``L_recon``) or the ``vmatch`` ablation; ``tpv`` and ``views``: the (images, h, v) of the
    contrastive groups' TPV frames and of the view groups."""
    (x_t, h_t, v_t), (x_h, h_h, v_h) = tpv, views
    g, k = b.fpv.shape[:2]
    dev = h_t.device
    if cfg.permute == "vmatch":
        cams = torch.from_numpy(np.concatenate([np.repeat(b.view, k), b.h_view.reshape(-1)])).to(dev)
        l_vm = losses.vmatch(torch.cat([v_t, v_h]), cams)
        m["loss/vmatch"] = l_vm.item()
        return l_vm
    per_pixel = cfg.pixel_scale == "pixel"
    rows = None if b.rows is None else torch.from_numpy(b.rows)
    perm_v = losses.derangement_rows(b.groups_total or g, k, gen, rows).to(dev)  # same TPV, other time
    r_v = model.decode(h_t, v_t[perm_v], "tpv")
    l_v = losses.permutation(r_v, x_t, per_pixel)
    g2, mv = b.h_tpv.shape[:2]
    h_rows = None if b.h_rows is None else torch.from_numpy(b.h_rows)
    perm_h = losses.derangement_rows(b.h_groups_total or g2, mv, gen, h_rows).to(dev)  # same time, other TPV
    r_h = model.decode(h_h[perm_h], v_h, "tpv")
    l_h = losses.permutation(r_h, x_h, per_pixel)
    recons += [r_v, r_h]
    targets += [x_t, x_h]
    m |= {"loss/permute_v": l_v.item(), "loss/permute_h": l_h.item()}
    return l_v + l_h


def _view_match(cfg: TrainConfig, b: Batch, h_h: torch.Tensor, m: dict[str, float]) -> torch.Tensor:
    """``view_match * view_spread``: the codes of one instant from the view group's cameras pulled
    together (its value goes into ``m``)."""
    l_vs = losses.view_spread(h_h.reshape(*b.h_tpv.shape[:2], -1))
    m["loss/view_spread"] = l_vs.item()
    return cfg.view_match * l_vs


def _camera_adv(
    adversary: CameraAdversary, h: torch.Tensor, camera: np.ndarray, m: dict[str, float]
) -> torch.Tensor:
    """The adversary's cross-entropy on TPV state codes ``h`` of cameras ``camera`` (metrics into ``m``)."""
    ce, metrics = adversary.loss(h, torch.from_numpy(camera.astype(np.int64)).to(h.device))
    m |= metrics
    return ce


def _all_pairs(mask: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """Flattened (anchor, other) indices of the True entries of a (G, K, K) mask."""
    g, k, _ = mask.shape
    gi, i, j = np.nonzero(mask)
    return torch.from_numpy(gi * k + i), torch.from_numpy(gi * k + j)


def tcn_multi_objective(
    model: nn.Module,
    b: Batch,
    cfg: TrainConfig,
    gen: torch.Generator,
    adversary: CameraAdversary | None = None,
) -> tuple[torch.Tensor, dict[str, float]]:
    """Multi-view TCN: anchor one view at t, positive the other view at t, negative the anchor's view
    at least ``xi`` away; both directions (FPV and TPV anchors), all valid negatives of the group; plus
    the ``adversary``'s camera loss on the TPV codes where it is on."""
    x = to_images(np.concatenate([b.fpv, b.tpv]), cfg.nhwc, model_device(model))
    h = model(x).h
    n = b.fpv.shape[0] * b.fpv.shape[1]
    h_f, h_t = h[:n], h[n:]
    a, o = (i.to(h.device) for i in _all_pairs(b.neg_mask))
    l_f = losses.triplet(h_f[a], h_t[a], h_f[o], cfg.margin)
    l_t = losses.triplet(h_t[a], h_f[a], h_t[o], cfg.margin)
    total = l_f + l_t
    m = {"loss/triplet_fpv": l_f.item(), "loss/triplet_tpv": l_t.item()}
    if adversary is not None:
        total = total + _camera_adv(adversary, h_t, np.repeat(b.view, b.fpv.shape[1]), m)
    m["loss/total"] = total.item()
    return total, m


def tcn_single_objective(
    model: nn.Module,
    b: Batch,
    cfg: TrainConfig,
    gen: torch.Generator,
    adversary: CameraAdversary | None = None,
) -> tuple[torch.Tensor, dict[str, float]]:
    """Single-view TCN on FPV only: the positive is the anchor's pair partner (1..pos_window steps away),
    negatives the frames of the group at least ``xi`` away."""
    h = model(to_images(b.fpv, cfg.nhwc, model_device(model))).h
    a, o = _all_pairs(b.neg_mask)
    g, k = b.positive.shape
    pos = torch.from_numpy((a.numpy() // k) * k + b.positive.reshape(-1)[a.numpy()])
    a, pos, o = a.to(h.device), pos.to(h.device), o.to(h.device)
    total = losses.triplet(h[a], h[pos], h[o], cfg.margin)
    return total, {"loss/triplet": total.item(), "loss/total": total.item()}


OBJECTIVES: dict[str, Objective] = {
    "dual-ae": dual_ae_objective,
    "tcn-multi": tcn_multi_objective,
    "tcn-single": tcn_single_objective,
}
