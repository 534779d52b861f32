"""Frame encoder (7 conv layers) and decoder (7 deconv layers), paper section IV-C.

For an S x S image (S = 4 * 2**k, 16 <= S <= 256) the encoder halves the resolution k times down to 4x4 with
stride-2 convolutions interleaved with stride-1 ones, and its 7th convolution covers the whole remaining map,
giving a 1x1 map of ``z_dim`` channels: the latent comes out of the convolutions, with no dense layer.
The decoder mirrors it.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from tpil.errors import TpilError

N_LAYERS = 7
ALLOWED_SIZES = (16, 32, 64, 128, 256)


def check_image_size(size: int) -> int:
    """Number of stride-2 layers for ``size``; raises a clear error for sizes the models do not take."""
    if size not in ALLOWED_SIZES:
        raise TpilError(f"image size {size} is not supported by the models; use one of {ALLOWED_SIZES}")
    return {16: 2, 32: 3, 64: 4, 128: 5, 256: 6}[size]


def _plan(size: int, width: int) -> list[tuple[int, int]]:
    """(stride, out_channels) of the first 6 conv layers; the 7th maps 4x4 -> 1x1.

    Stride-2 layers go to the even positions first (0, 2, 4), then to the odd ones from the end, so that
    stride-1 layers sit between downsamplings. Channels start at ``width`` and double at each later
    stride-2 layer: for 64x64 and width 16, strides 2,1,2,1,2,2 and channels 16,16,32,32,64,128.
    """
    k = check_image_size(size)
    order = [0, 2, 4, 5, 3, 1]
    strides = [1] * (N_LAYERS - 1)
    for i in order[:k]:
        strides[i] = 2
    chans, c, seen_stride2 = [], width, False
    for st in strides:
        if st == 2:
            if seen_stride2:
                c = min(c * 2, width * 8)
            seen_stride2 = True
        chans.append(c)
    return list(zip(strides, chans, strict=True))


def init_weights(net: nn.Sequential, first_input_1x1: bool = False) -> None:
    """He (Kaiming) normal init, fan-in mode, for the conv layers of ``net``: gain sqrt(2 / (1 + 0.2^2))
    where a LeakyReLU(0.2) follows, 1 for the last layer; zero biases.

    PyTorch's default init shrinks the signal at every layer: after 7 convolutions the embeddings of all
    frames had cosine similarity >= 0.997, and the triplet / contrastive losses sat at their collapsed
    value (TCN: exactly its margin) for most of a run. A transposed convolution's fan-in is
    ``in_channels * kernel_area / stride^2`` (the taps that reach one output pixel), ``in_channels`` for
    the decoder's first layer, whose input is 1x1 (``first_input_1x1``)."""
    convs = [m for m in net if isinstance(m, nn.Conv2d | nn.ConvTranspose2d)]
    for i, m in enumerate(convs):
        gain = 1.0 if i == len(convs) - 1 else nn.init.calculate_gain("leaky_relu", 0.2)
        kh, kw = m.kernel_size
        if isinstance(m, nn.ConvTranspose2d):
            taps = 1 if (i == 0 and first_input_1x1) else kh * kw / (m.stride[0] * m.stride[1])
            fan_in = m.in_channels * taps
        else:
            fan_in = m.in_channels * kh * kw
        nn.init.normal_(m.weight, 0.0, gain / fan_in**0.5)
        assert m.bias is not None
        nn.init.zeros_(m.bias)


class FrameEncoder(nn.Module):
    """x: (B, 3, S, S) float in [0, 1] -> z: (B, z_dim).

    :param size: image side S.
    :param z_dim: latent size.
    :param width: channels of the first layer; doubled at each later stride-2 layer (at most 8x).
    """

    def __init__(self, size: int, z_dim: int, width: int = 16) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c_in = 3
        for stride, c_out in _plan(size, width):
            layers += [nn.Conv2d(c_in, c_out, 4 if stride == 2 else 3, stride, 1), nn.LeakyReLU(0.2)]
            c_in = c_out
        layers.append(nn.Conv2d(c_in, z_dim, 4))  # 4x4 -> 1x1: the 7th convolution
        self.net = nn.Sequential(*layers)
        init_weights(self.net)
        self.size = size
        self.z_dim = z_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The convolutions run in the autocast dtype (bf16 when training asks for it); the code head, the
        7th convolution that makes ``z``, always in the weights' dtype (a no-op without autocast)."""
        *body, head = self.net
        for layer in body:
            x = layer(x)
        with torch.autocast(x.device.type, enabled=False):
            dtype = next(head.parameters()).dtype
            return head(x.to(dtype)).flatten(1)  # (B, z_dim, 1, 1) -> (B, z_dim)


class FrameDecoder(nn.Module):
    """z: (B, z_dim) -> x_hat: (B, 3, S, S) in [0, 1] (sigmoid), 7 transposed convolutions."""

    def __init__(self, size: int, z_dim: int, width: int = 16) -> None:
        super().__init__()
        plan = _plan(size, width)
        chans = [c for _, c in plan]
        layers: list[nn.Module] = [nn.ConvTranspose2d(z_dim, chans[-1], 4), nn.LeakyReLU(0.2)]  # 1x1 -> 4x4
        c_in = chans[-1]
        for i in range(len(plan) - 1, -1, -1):
            stride = plan[i][0]
            c_out = chans[i - 1] if i > 0 else 3
            if stride == 2:
                layers.append(nn.ConvTranspose2d(c_in, c_out, 4, 2, 1))
            else:
                layers.append(nn.ConvTranspose2d(c_in, c_out, 3, 1, 1))
            if i > 0:
                layers.append(nn.LeakyReLU(0.2))
            c_in = c_out
        self.net = nn.Sequential(*layers)
        init_weights(self.net, first_input_1x1=True)
        self.size = size

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.net(z[:, :, None, None]))  # (B, z_dim) -> (B, z_dim, 1, 1) -> (B, 3, S, S)


def to_images(
    frames: np.ndarray, channels_last: bool = False, device: torch.device | None = None
) -> torch.Tensor:
    """uint8 (..., H, W, 3) -> float (N, 3, H, W) in [0, 1], of torch's default dtype (on ``device``: the
    uint8 frames travel, 4x smaller than floats)."""
    x = torch.from_numpy(np.ascontiguousarray(frames)).reshape(-1, *frames.shape[-3:])
    if device is not None and device.type != "cpu":
        x = x.to(device, non_blocking=True)
    x = x.permute(0, 3, 1, 2).to(torch.get_default_dtype()).div_(255.0)  # (N, H, W, 3) -> (N, 3, H, W)
    return x.contiguous(memory_format=torch.channels_last) if channels_last else x.contiguous()
