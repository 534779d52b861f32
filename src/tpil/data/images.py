"""Frames from outside made into the dataset's square images (the importers' shared step)."""

from __future__ import annotations

import numpy as np


def square(frame: np.ndarray, size: int) -> np.ndarray:
    """Centre crop to the shorter side, then bicubic resize to ``size`` (a no-op on size x size frames)."""
    h, w = frame.shape[:2]
    s = min(h, w)
    top, left = (h - s) // 2, (w - s) // 2
    crop = np.ascontiguousarray(frame[top : top + s, left : left + s, :3])
    if s == size:
        return crop.astype(np.uint8)
    from PIL import Image

    return np.asarray(Image.fromarray(crop.astype(np.uint8)).resize((size, size), Image.Resampling.BICUBIC))
