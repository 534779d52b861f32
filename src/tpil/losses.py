"""The paper's losses as pure functions (section IV-B). Shapes: B batch, N negatives, D code size.

``sg`` in the paper is ``Tensor.detach()`` here. Every loss computes in fp32 even under bf16 autocast
(:func:`fp32`): the cosine critic scaled by ``tau`` and the sums of squared pixel errors are where bf16's
8-bit mantissa loses the signal, while the convolutions keep the speed.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

import torch
import torch.nn.functional as F

Fn = TypeVar("Fn", bound=Callable[..., Any])


HALF = (torch.bfloat16, torch.float16)


def fp32(fn: Fn) -> Fn:
    """Run ``fn`` with autocast off and its half-precision tensor arguments in fp32 (a no-op in fp32 or
    fp64 training)."""

    @functools.wraps(fn)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        def up(x: Any) -> Any:
            return x.float() if isinstance(x, torch.Tensor) and x.dtype in HALF else x

        device = next((a.device.type for a in args if isinstance(a, torch.Tensor)), "cpu")
        with torch.autocast(device, enabled=False):
            return fn(*(up(a) for a in args), **{k: up(v) for k, v in kwargs.items()})

    return wrapped  # type: ignore[return-value]


@fp32
def critic(h1: torch.Tensor, h2: torch.Tensor, tau: float) -> torch.Tensor:
    """Log of the paper's critic ``d(h1, h2) = exp(cos(h1, h2) * tau)``: ``cos * tau``, on the last axis."""
    return F.cosine_similarity(h1, h2, dim=-1, eps=1e-8) * tau


@fp32
def time_contrastive(
    anchor: torch.Tensor,
    positive: torch.Tensor,
    negatives: torch.Tensor,
    tau: float,
    mask: torch.Tensor | None = None,
    weights: torch.Tensor | None = None,
) -> torch.Tensor:
    """InfoNCE time-contrastive loss, positive and negatives under stop-gradient:

    ``-log d(a, sg(p)) / (d(a, sg(p)) + sum_i w_i d(a, sg(n_i)))`` averaged over the batch (``w_i = 1``
    unless ``weights``: a negative of weight ``w`` counts as ``w`` copies of it).

    :param anchor: (B, D).
    :param positive: (B, D), the other modality at the anchor's timestep.
    :param negatives: (B, N, D), frames at least ``xi`` steps away.
    :param tau: scale of the cosine inside the exponential.
    :param mask: optional (B, N) bool, True where a negative counts (for in-batch negatives).
    :param weights: optional (N,) or (B, N) positive weights of the negatives.
    :return: scalar.
    """
    pos = critic(anchor, positive.detach(), tau)  # (B,)
    neg = critic(anchor[:, None, :], negatives.detach(), tau)  # (B, N)
    if weights is not None:
        neg = neg + torch.log(weights)
    if mask is not None:
        neg = neg.masked_fill(~mask, float("-inf"))
    logits = torch.cat([pos[:, None], neg], dim=1)  # (B, 1 + N)
    return (torch.logsumexp(logits, dim=1) - pos).mean()


@fp32
def match(h_tpv: torch.Tensor, h_fpv: torch.Tensor) -> torch.Tensor:
    """``E ||h^T - sg(h^F)||_2``: (B, D), (B, D) -> scalar mean L2 distance; FPV codes are the reference."""
    return (h_tpv - h_fpv.detach()).norm(dim=1).mean()


def view_spread(h: torch.Tensor) -> torch.Tensor:
    """``E ||u_i - mean_j u_j||_2`` over the M views of each group, ``u = h / ||h||``: (G, M, D) -> scalar,
    the mean distance of a view's unit code from its group's mean (0 when every camera gives the same
    direction; on unit codes, so that shrinking ``h`` cannot lower it: the critic is a cosine)."""
    u = torch.nn.functional.normalize(h, dim=-1)
    return (u - u.mean(dim=1, keepdim=True)).norm(dim=-1).mean()


@fp32
def reconstruction(recon: torch.Tensor, target: torch.Tensor, per_pixel: bool = False) -> torch.Tensor:
    """``E_x sum (G(F(x)) - x)^2``: (B, C, H, W) x2 -> mean over B of the per-image sum of squared errors.

    ``per_pixel=True`` divides by the C*H*W values of an image (the mean squared error).
    """
    sse = (recon - target).pow(2).flatten(1).sum(dim=1)  # (B,)
    return (sse / recon[0].numel() if per_pixel else sse).mean()


@fp32
def permutation(recon: torch.Tensor, target: torch.Tensor, per_pixel: bool = False) -> torch.Tensor:
    """The representation permutation error ``E ||G([h_i, v_k]) - x_i||_2`` (paper: an L2 norm, not
    squared): (B, C, H, W) reconstructions from swapped codes and their targets -> scalar.

    ``per_pixel=True`` divides the norm by sqrt(C*H*W) (the root mean squared error).
    """
    norm = (recon - target).flatten(1).norm(dim=1)  # (B,)
    return (norm / recon[0].numel() ** 0.5 if per_pixel else norm).mean()


def derangement(groups: int, k: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """Indices that pair each of ``groups * k`` items (``k`` consecutive items a group) with ANOTHER item
    of its own group: a random cyclic shift of a random order inside each group, so ``perm[i] != i``.

    :return: (groups * k,) long; requires k >= 2.
    """
    if k < 2:
        raise ValueError("a permutation needs at least 2 items per group")
    order = torch.argsort(torch.rand(groups, k, generator=generator), dim=1)  # (G, k) random order
    shift = torch.randint(1, k, (groups, 1), generator=generator)  # (G, 1) in 1..k-1
    pos = torch.argsort(order, dim=1)  # position of each item in the order
    partner = torch.gather(order, 1, (pos + shift) % k)  # (G, k)
    return (partner + torch.arange(groups)[:, None] * k).reshape(-1)


def derangement_rows(
    groups_total: int, k: int, generator: torch.Generator | None, rows: torch.Tensor | None
) -> torch.Tensor:
    """:func:`derangement` drawn for all ``groups_total`` groups, restricted to ``rows`` (None: all) and
    re-indexed to those rows' items: a slice of a global batch gets the permutation the whole batch would."""
    full = derangement(groups_total, k, generator)
    if rows is None:
        return full
    local = full.reshape(groups_total, k)[rows] - (rows * k)[:, None]
    return (local + torch.arange(len(rows))[:, None] * k).reshape(-1)


@fp32
def triplet(
    anchor: torch.Tensor, positive: torch.Tensor, negative: torch.Tensor, margin: float
) -> torch.Tensor:
    """TCN triplet loss ``mean max(0, ||a - p||^2 - ||a - n||^2 + margin)``: (B, D) x3 -> scalar."""
    d_pos = (anchor - positive).pow(2).sum(dim=1)
    d_neg = (anchor - negative).pow(2).sum(dim=1)
    return F.relu(d_pos - d_neg + margin).mean()


@fp32
def vmatch(v: torch.Tensor, view: torch.Tensor) -> torch.Tensor:
    """The Table II ablation ``L_vmatch = L_vsim + L_vdissim`` over all pairs of a batch of TPV codes.

    The paper writes ``L_vsim = cos(v_i, v_j)`` for pairs from the same TPV, which minimised would push
    same-view codes apart; we read it as the similarity term ``1 - cos(v_i, v_j)`` (same view) and keep
    ``L_vdissim = max(cos(v_i, v_j), 0)`` (different views).

    :param v: (B, Dv) viewpoint codes. :param view: (B,) long, the TPV index of each code.
    :return: scalar, mean over the same-view pairs plus mean over the different-view pairs.
    """
    vn = F.normalize(v, dim=1, eps=1e-8)
    cos = vn @ vn.T  # (B, B)
    same = view[:, None] == view[None, :]
    off_diag = ~torch.eye(len(v), dtype=torch.bool, device=v.device)
    sim_pairs, dis_pairs = same & off_diag, ~same
    zero = v.sum() * 0.0
    l_sim = (1.0 - cos[sim_pairs]).mean() if sim_pairs.any() else zero
    l_dis = F.relu(cos[dis_pairs]).mean() if dis_pairs.any() else zero
    return l_sim + l_dis
