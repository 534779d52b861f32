"""Build a representation from its spec, or load a trained one from its run directory.

Every model implements :class:`Representation`; evaluation and imitation depend only on it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import torch
from torch import nn

from tpil import checkpoint as ckpt
from tpil.errors import TpilError
from tpil.models.dual_ae import V_DIMS, DualAutoEncoder
from tpil.models.frames import check_image_size
from tpil.models.tcn import TCN

MODELS = ("dual-ae", "tcn-multi", "tcn-single")
DEVICES = ("auto", "cpu", "cuda")


def resolve_device(name: str) -> torch.device:
    """``auto``: CUDA when torch sees a GPU, else the CPU; ``cuda`` without one is an error naming
    the flag."""
    if name not in DEVICES:
        raise TpilError(f"--device must be one of {', '.join(DEVICES)}, got {name!r}")
    if name == "cuda" and not torch.cuda.is_available():
        raise TpilError("--device cuda: torch sees no CUDA GPU here (torch.cuda.is_available() is False); "
                        "use --device cpu or auto")  # fmt: skip
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def native_bf16(device: torch.device) -> bool:
    """Whether ``device`` runs bf16 convolutions natively: a CPU with AVX512-BF16 or AMX, where bf16
    autocast is faster than fp32 (it is far slower without them; BENCHMARKS.md has the ratios). GPUs
    answer False, so ``auto`` keeps fp32 there."""
    if device.type != "cpu":
        return False
    probes = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")  # torch.cpu's own CPUID checks
    return any(bool(getattr(torch.cpu, name, lambda: False)()) for name in probes)


def fast_channels_last(device: torch.device) -> bool:
    """Whether NHWC convolutions are the faster layout: AVX-512 CPUs (BENCHMARKS.md, "bf16 autocast and
    channels-last"); off elsewhere."""
    return device.type == "cpu" and torch.backends.cpu.get_cpu_capability().startswith("AVX512")


def model_device(model: nn.Module) -> torch.device:
    return next(model.parameters()).device


@runtime_checkable
class Representation(Protocol):
    """What evaluation and imitation use of a model: per-view codes of (B, 3, S, S) images in [0, 1]."""

    size: int
    h_dim: int
    v_dim: int

    def encode(self, x: torch.Tensor, view: str) -> tuple[torch.Tensor, torch.Tensor]:
        """-> (h (B, h_dim), v (B, v_dim)); ``v`` is (B, 0) for a model without a viewpoint code."""
        ...

    def embed(self, x: torch.Tensor, view: str) -> torch.Tensor:
        """The state code ``h`` used for alignment and rewards, (B, h_dim)."""
        ...


@dataclass(frozen=True)
class ModelSpec:
    """The architecture of a run, as stored in the ``model`` section of its ``config.json``.

    :param name: ``dual-ae``, ``tcn-multi`` or ``tcn-single``. :param image_size: image side.
    :param h_dim: state code size. :param v_dim: viewpoint code size (dual-ae only).
    :param width: first-layer channels."""

    name: str
    image_size: int
    h_dim: int = 16
    v_dim: int = 8
    width: int = 16

    def __post_init__(self) -> None:
        if self.name not in MODELS:
            raise TpilError(f"model: must be one of {', '.join(MODELS)}, got {self.name!r}")
        check_image_size(self.image_size)
        if self.name == "dual-ae" and self.v_dim not in V_DIMS:
            raise TpilError(f"v_dim: must be one of {V_DIMS} for dual-ae, got {self.v_dim}")
        for name in ("h_dim", "width"):
            if getattr(self, name) < 1:
                raise TpilError(f"{name}: must be at least 1, got {getattr(self, name)}")

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        if self.name != "dual-ae":
            d["v_dim"] = 0
        return d


def build(spec: ModelSpec) -> nn.Module:
    """A freshly initialised model (seed torch first for reproducible weights)."""
    if spec.name == "dual-ae":
        return DualAutoEncoder(spec.image_size, spec.h_dim, spec.v_dim, spec.width)
    return TCN(spec.image_size, spec.h_dim, spec.width)


def load(run: str | Path, device: str | torch.device = "cpu") -> tuple[nn.Module, dict[str, Any]]:
    """The trained model of a run directory (its ``config.json`` and safetensors weights; no code is
    executed), in eval mode on ``device``, and the run's config."""
    config = ckpt.read_config(run)
    try:
        m = config["model"]
        spec = ModelSpec(m["name"], int(m["image_size"]), int(m["h_dim"]), int(m["v_dim"]), int(m["width"]))
    except (KeyError, TypeError, ValueError) as e:
        raise TpilError(
            f"{Path(run) / ckpt.CONFIG}: missing or bad model field {e}; is this a tpil run?"
        ) from None
    model = build(spec)
    ckpt.load_weights(Path(run), model)
    model.eval()
    return model.to(device if isinstance(device, torch.device) else resolve_device(device)), config
