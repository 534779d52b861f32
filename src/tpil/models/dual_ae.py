"""The paper's dual auto-encoder (section IV-A): F_theta/G_theta for FPV, F_phi/G_phi for TPV, z = [h, v]."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from tpil.errors import TpilError
from tpil.models.frames import FrameDecoder, FrameEncoder

V_DIMS = (0, 4, 8, 12)


@dataclass
class DualAEOutput:
    """Codes and reconstructions of a batch; ``v`` has shape (B, 0) when ``v_dim == 0``."""

    h: torch.Tensor  # (B, h_dim)
    v: torch.Tensor  # (B, v_dim)
    recon: torch.Tensor  # (B, 3, S, S)


class DualAutoEncoder(nn.Module):
    """Two auto-encoders, one per modality, sharing only the latent layout.

    :param size: image side.
    :param h_dim: state code size (16 in every model of the paper).
    :param v_dim: viewpoint code size, one of (0, 4, 8, 12); 0 means no split.
    :param width: first-layer channels of every encoder/decoder.
    """

    def __init__(self, size: int = 64, h_dim: int = 16, v_dim: int = 8, width: int = 16) -> None:
        super().__init__()
        if v_dim not in V_DIMS:
            raise TpilError(f"--v-dim must be one of {V_DIMS}, got {v_dim}")
        self.size, self.h_dim, self.v_dim = size, h_dim, v_dim
        z = h_dim + v_dim
        self.enc_fpv = FrameEncoder(size, z, width)  # F_theta
        self.dec_fpv = FrameDecoder(size, z, width)  # G_theta
        self.enc_tpv = FrameEncoder(size, z, width)  # F_phi
        self.dec_tpv = FrameDecoder(size, z, width)  # G_phi

    def _split(self, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return z[:, : self.h_dim], z[:, self.h_dim :]

    def encode(self, x: torch.Tensor, view: str) -> tuple[torch.Tensor, torch.Tensor]:
        """x: (B, 3, S, S) in [0, 1]; view "fpv" or "tpv" -> (h (B, h_dim), v (B, v_dim))."""
        enc = self.enc_fpv if view == "fpv" else self.enc_tpv
        return self._split(enc(x))

    def decode(self, h: torch.Tensor, v: torch.Tensor, view: str) -> torch.Tensor:
        """[h, v] -> (B, 3, S, S)."""
        dec = self.dec_fpv if view == "fpv" else self.dec_tpv
        return dec(torch.cat([h, v], dim=1))

    def forward(self, x: torch.Tensor, view: str) -> DualAEOutput:
        h, v = self.encode(x, view)
        return DualAEOutput(h=h, v=v, recon=self.decode(h, v, view))

    def embed(self, x: torch.Tensor, view: str) -> torch.Tensor:
        """The state code h used for alignment and rewards, (B, h_dim)."""
        return self.encode(x, view)[0]
