"""An adversarial camera classifier on the state code (``--camera-adv``), a penalty on camera information
in ``h`` that the paper does not have.

A small MLP learns to name the TPV camera (its index in the rig) from ``h``; the gradient that reaches
the encoder through it is reversed and scaled (Ganin & Lempitsky, ICML 2015), so the encoder is trained to
make the classifier fail while the classifier keeps trying. On a random rig (``tpil collect panda --rig
random``) index ``k`` is a sector of azimuths, not one pose, so the classifier names a side of the desk.

Training-only: the classifier's weights live in the trainer checkpoint (``--resume`` restores them), never
in ``model.safetensors``, so a run trained with it loads and embeds like any other.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn


class _Reverse(torch.autograd.Function):
    """Identity forward, ``-weight * grad`` backward."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor, weight: float) -> torch.Tensor:
        ctx.weight = weight
        return x.view_as(x)

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor, None]:
        return -ctx.weight * grad, None


def reverse_gradient(x: torch.Tensor, weight: float) -> torch.Tensor:
    """``x`` unchanged; the gradient through it multiplied by ``-weight``."""
    out: torch.Tensor = _Reverse.apply(x, weight)
    return out


class CameraAdversary(nn.Module):
    """``h`` (B, D) -> logits over ``num_cameras``; :meth:`loss` is its cross-entropy through a reversed
    gradient of ``weight``."""

    def __init__(self, h_dim: int, num_cameras: int, weight: float, hidden: int = 64) -> None:
        super().__init__()
        self.weight = weight
        self.net = nn.Sequential(nn.Linear(h_dim, hidden), nn.ReLU(), nn.Linear(hidden, num_cameras))

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        return self.net(h)

    def loss(self, h: torch.Tensor, camera: torch.Tensor) -> tuple[torch.Tensor, dict[str, float]]:
        """Cross-entropy of the classifier on ``h`` reversed into the encoder, and its metrics (the
        cross-entropy and the classifier's batch accuracy; chance is ``1 / num_cameras``)."""
        logits = self(reverse_gradient(h.float(), self.weight))
        ce = nn.functional.cross_entropy(logits, camera)
        acc = (logits.argmax(dim=1) == camera).float().mean()
        return ce, {"loss/camera_adv": ce.item(), "adv/camera_accuracy": acc.item()}
