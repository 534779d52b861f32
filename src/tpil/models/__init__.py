"""Representation models: the paper's dual auto-encoder and the TCN baselines."""

from tpil.models.dual_ae import DualAEOutput, DualAutoEncoder
from tpil.models.frames import FrameDecoder, FrameEncoder, check_image_size, to_images
from tpil.models.tcn import TCN, TCNOutput

__all__ = [
    "TCN",
    "DualAEOutput",
    "DualAutoEncoder",
    "FrameDecoder",
    "FrameEncoder",
    "TCNOutput",
    "check_image_size",
    "to_images",
]
