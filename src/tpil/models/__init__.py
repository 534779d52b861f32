"""Representation models: the paper's dual auto-encoder and the TCN baselines."""

from tpil.models.dual_ae import DualAEOutput, DualAutoEncoder
from tpil.models.frames import FrameDecoder, FrameEncoder, check_image_size, to_images
from tpil.models.registry import (
    DEVICES,
    MODELS,
    ModelSpec,
    Representation,
    build,
    fast_channels_last,
    load,
    model_device,
    native_bf16,
    resolve_device,
)
from tpil.models.tcn import TCN, TCNOutput

__all__ = [
    "DEVICES",
    "MODELS",
    "TCN",
    "DualAEOutput",
    "DualAutoEncoder",
    "FrameDecoder",
    "FrameEncoder",
    "ModelSpec",
    "Representation",
    "TCNOutput",
    "build",
    "check_image_size",
    "fast_channels_last",
    "load",
    "model_device",
    "native_bf16",
    "resolve_device",
    "to_images",
]
