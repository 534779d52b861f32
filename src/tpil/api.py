"""The one call a user needs to get state codes out of a trained run: ``tpil.load(run).embed(frames, view)``.

.. code-block:: python

    import tpil

    rep = tpil.load("runs/panda-v8")        # any trained run: dual AE or TCN
    h = rep.embed(frames, "tpv")            # uint8 (N, H, W, 3) -> float32 (N, h_dim), batched

The :class:`~tpil.models.Representation` protocol (``encode`` / ``embed`` on float tensors) stays underneath,
as ``rep.model``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from tpil.errors import TpilError
from tpil.evaluate import embed_frames
from tpil.models import load as load_model
from tpil.models import resolve_device

VIEWS = ("fpv", "tpv")


class Representation:
    """A trained run's frozen encoders, for numpy frames.

    :param model: the run's model (eval mode). :param config: the run's ``config.json``.
    :param batch: frames per forward pass.
    """

    def __init__(self, model: nn.Module, config: dict[str, Any], batch: int = 256) -> None:
        self.model, self.config, self.batch = model, config, batch
        self.image_size = int(config["model"]["image_size"])
        self.h_dim = int(config["model"]["h_dim"])

    @property
    def device(self) -> torch.device:
        return next(self.model.parameters()).device

    def embed(self, frames: np.ndarray, view: str) -> np.ndarray:
        """State codes ``h`` (N, h_dim) float32 of uint8 frames (N, H, W, 3) (or one frame (H, W, 3)) seen
        from ``view``: ``fpv`` (the agent's own camera) or ``tpv`` (a third-person camera)."""
        if view not in VIEWS:
            raise TpilError(f"view must be fpv or tpv, got {view!r}")
        x = np.asarray(frames)
        one = x.ndim == 3
        if one:
            x = x[None]
        if x.ndim != 4 or x.shape[1:] != (self.image_size, self.image_size, 3) or x.dtype != np.uint8:
            raise TpilError(
                f"frames must be uint8 (N, {self.image_size}, {self.image_size}, 3) for this run, got "
                f"{x.dtype} {tuple(np.asarray(frames).shape)}"
            )
        if self.config.get("train", {}).get("model") == "tcn-single" and view == "tpv":
            raise TpilError("a single-view TCN never saw third-person frames: embed them with view 'fpv'")
        h = embed_frames(self.model, x, view, batch=self.batch).astype(np.float32)
        return h[0] if one else h


def load(run: str | Path, device: str = "auto") -> Representation:
    """The trained representation in run directory ``run`` (safetensors weights and ``config.json``; no
    code is executed), on ``device`` (``auto``: CUDA when torch sees a GPU)."""
    model, config = load_model(run, resolve_device(device))
    return Representation(model, config)
