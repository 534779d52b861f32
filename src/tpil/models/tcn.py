"""Time-contrastive network baseline (Sermanet et al.): ONE encoder for FPV and TPV, no decoder."""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from tpil.models.frames import FrameEncoder


@dataclass
class TCNOutput:
    h: torch.Tensor  # (B, h_dim), unit L2 norm


class TCN(nn.Module):
    """The same 7-conv stack as the dual AE's encoders, shared by both views; unit-norm 16-d embedding."""

    def __init__(self, size: int = 64, h_dim: int = 16, width: int = 16) -> None:
        super().__init__()
        self.size, self.h_dim, self.v_dim = size, h_dim, 0
        self.encoder = FrameEncoder(size, h_dim, width)

    def forward(self, x: torch.Tensor, view: str = "any") -> TCNOutput:
        return TCNOutput(h=F.normalize(self.encoder(x), dim=1))

    def encode(self, x: torch.Tensor, view: str = "any") -> tuple[torch.Tensor, torch.Tensor]:
        """-> (h (B, h_dim), an empty viewpoint code (B, 0)): the Representation protocol."""
        h = self.forward(x).h
        return h, h.new_zeros((h.shape[0], 0))

    def embed(self, x: torch.Tensor, view: str = "any") -> torch.Tensor:
        """(B, 3, S, S) -> (B, h_dim); ``view`` is ignored (one encoder for all views)."""
        return self.forward(x).h
