"""``tpil train``'s configuration: every field documented, every range checked on construction."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

from tpil.errors import TpilError
from tpil.models import MODELS, ModelSpec, fast_channels_last, native_bf16, resolve_device
from tpil.models.dual_ae import V_DIMS

PERMUTE_MODES = ("permute", "vmatch", "none")
PRECISIONS = ("auto", "fp32", "bf16")


@dataclass(frozen=True)
class TrainConfig:
    """``tpil train``. Paper-fixed values: h_dim 16, v_dim in {0, 4, 8, 12}, alpha = beta = 1, 7 conv +
    7 deconv layers. The rest is ours:

    :param data: dataset (.h5) with a train and a test split.
    :param out: run directory.
    :param model: ``dual-ae`` (ours), ``tcn-multi`` (one encoder for FPV and TPV, triplet loss) or
        ``tcn-single`` (FPV only: positives within ``pos_window``, negatives ``xi`` away).
    :param v_dim: viewpoint code size (dual-ae); 0 = no split, no permutation loss.
    :param h_dim: state code size (16 in every model of the paper).
    :param width: first-layer channels (16..128 through the stack): 460+ images/s on 2 cores.
    :param steps: optimizer steps.
    :param lr: Adam learning rate.
    :param groups: contrastive groups per step (one trajectory and TPV view each).
    :param k: timesteps per group; every other frame of the group at least ``xi`` away is a negative.
    :param xi: minimum distance of a negative in steps (10% of a full 50-step Panda episode).
    :param pos_window: single-view TCN positive window.
    :param h_groups: (trajectory, timestep) groups per step for the state permutation ``L_h``.
    :param h_views: TPVs per such group.
    :param tau: scale of the cosine in the critic (CMC's temperature 0.1 = scale 10).
    :param margin: triplet margin for TCN on unit-norm embeddings.
    :param alpha: weight of ``L_tc``. :param beta: weight of ``L_permute``.
    :param view_match: weight of a penalty on camera information in ``h``: the mean distance of each
        view's state code from the mean code of its view group (one instant, ``h_views`` cameras); 0: off
        (the paper has none). Needs the view groups (``v_dim`` > 0, ``permute`` not ``none``).
    :param camera_adv: weight of the reversed gradient of an adversarial camera classifier on the TPV
        state codes (:mod:`tpil.train.adversary`); 0: off (the paper has none). Not for ``tcn-single``,
        which has no TPV codes.
    :param hard_negatives: add hard negatives to ``L_tc`` (dual-ae): the frame of an off-path sibling
        (``tpil collect --off-path``: the same episode with the hand off the expert's path) at the anchor's
        own timestep, where the two states are ``hard_min`` metres or more apart. Same time, different
        state: the codes must tell them apart (the paper has none).
    :param hard_min: metres between the hand and object positions (together) of the two trajectories at a
        timestep for the sibling's frame to count as a negative.
    :param hard_weight: how many negatives a hard negative counts as in ``L_tc`` (its term of the sum
        weighted; 1: one like any other).
    :param recon: include ``L_recon`` (Table II: off in "L_tc + L_permute").
    :param permute: ``permute`` (the paper's), ``vmatch`` (Table II ablation) or ``none``.
    :param pixel_scale: ``pixel`` (default): L_recon and L_permute per pixel value (MSE and RMSE);
        ``image``: the per-image sum of squared errors and L2 norm as the paper writes them (on Panda
        64x64 that recon term swamps L_tc: docs/representation.md).
    :param shift: camera-jitter augmentation in pixels (0: off, the paper has none); see
        :class:`~tpil.data.samplers.MultiViewSampler`. Against overfitting few trajectories.
    :param color: colour-jitter augmentation, the largest relative change of brightness, contrast and
        saturation, drawn per view (0: off, the paper has none).
    :param seed: seeds the weights, the sampler and the permutations.
    :param eval_every: steps between alignment evaluations during training (TensorBoard, the run's
        ``history``): on ``val_data`` when given, else on the test split.
    :param val_data: a dataset whose trajectories (all of them) are the validation set of those
        evaluations, for choosing a training budget without looking at the test split; the final
        evaluation stays on the test split.
    :param ckpt_every: steps between checkpoints.
    :param precision: ``auto`` (bf16 where the CPU has native bf16, AVX512-BF16 or AMX, else fp32),
        ``fp32`` or ``bf16`` (autocast for the convolutions; code heads, critic and losses stay fp32);
        ``fp32`` gives numbers comparable across machines.
    :param channels_last: NHWC memory format for the convolutions: ``auto`` (on for AVX-512 CPUs, where
        it is faster), ``on`` or ``off``.
    :param threads: torch threads (0: all cores).
    :param stream: read training frames from the file as they are sampled instead of loading the train
        split: ``auto`` (when the split is larger than half the memory available), ``on`` or ``off``.
        The same frames, the same numbers; for datasets larger than memory.
    :param device: auto (CUDA when torch sees a GPU), cpu or cuda; the CPU path is what tests and CI run.
    """

    data: str
    out: str
    model: str = "dual-ae"
    v_dim: int = 8
    h_dim: int = 16
    width: int = 16
    steps: int = 2000
    lr: float = 3e-4
    groups: int = 4
    k: int = 16
    xi: int = 5
    pos_window: int = 2
    h_groups: int = 4
    h_views: int = 4
    tau: float = 10.0
    margin: float = 0.2
    alpha: float = 1.0
    beta: float = 1.0
    view_match: float = 0.0
    camera_adv: float = 0.0
    hard_negatives: bool = False
    hard_min: float = 0.03
    hard_weight: float = 1.0
    recon: bool = True
    permute: str = "permute"
    pixel_scale: str = "pixel"
    shift: int = 0
    color: float = 0.0
    seed: int = 0
    eval_every: int = 250
    val_data: str = ""
    ckpt_every: int = 250
    precision: str = "auto"
    channels_last: str = "auto"
    threads: int = 0
    device: str = "auto"
    stream: str = "auto"

    def __post_init__(self) -> None:
        """Every field that can be out of range is refused here, naming it (CLI, ``--set`` and Python)."""
        if self.model not in MODELS:
            raise TpilError(f"--model must be one of {', '.join(MODELS)}, got {self.model!r}")
        if self.v_dim not in V_DIMS:
            raise TpilError(f"--v-dim must be one of {V_DIMS}, got {self.v_dim}")
        if self.model != "dual-ae" and self.v_dim not in (0, 8):
            raise TpilError(
                f"--v-dim applies to --model dual-ae only (got {self.model} with --v-dim {self.v_dim})"
            )
        if self.permute not in PERMUTE_MODES:
            raise TpilError(f"--permute must be one of {', '.join(PERMUTE_MODES)}, got {self.permute!r}")
        if self.pixel_scale not in ("image", "pixel"):
            raise TpilError(f"--pixel-scale must be image or pixel, got {self.pixel_scale!r}")
        if self.stream not in ("auto", "on", "off"):
            raise TpilError(f"--stream must be auto, on or off, got {self.stream!r}")
        resolve_device(self.device)  # an unknown device, or cuda without a GPU, is refused here
        if self.precision not in PRECISIONS:
            raise TpilError(f"--precision must be one of {', '.join(PRECISIONS)}, got {self.precision!r}")
        if isinstance(self.channels_last, bool):  # configs written before ``auto`` hold a boolean
            object.__setattr__(self, "channels_last", "on" if self.channels_last else "off")
        if self.channels_last not in ("auto", "on", "off"):
            raise TpilError(f"--channels-last must be auto, on or off, got {self.channels_last!r}")
        for name in ("steps", "groups", "k", "xi", "h_views"):
            if getattr(self, name) < 1:
                raise TpilError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")
        if self.k % 2 or self.k < 2:
            raise TpilError(f"--k must be even and at least 2, got {self.k}")
        for name in ("h_dim", "width", "eval_every", "ckpt_every", "h_groups", "pos_window"):
            if getattr(self, name) < 1:
                raise TpilError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")
        for name in ("seed", "threads"):
            if getattr(self, name) < 0:
                raise TpilError(f"--{name} must be 0 or more, got {getattr(self, name)}")
        for name in ("lr", "tau"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise TpilError(f"--{name} must be a positive number, got {getattr(self, name)}")
        for name in ("margin", "alpha", "beta"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise TpilError(f"--{name} must be a number >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.view_match < math.inf:  # False for NaN too
            raise TpilError(f"--view-match must be 0 (off) or a positive weight, got {self.view_match}")
        if not 0.0 <= self.camera_adv < math.inf:
            raise TpilError(f"--camera-adv must be 0 (off) or a positive weight, got {self.camera_adv}")
        if self.camera_adv and self.model == "tcn-single":
            raise TpilError("--camera-adv needs TPV codes; --model tcn-single has none (use tcn-multi)")
        if self.hard_negatives and self.model != "dual-ae":
            raise TpilError(f"--hard-negatives applies to --model dual-ae only (got {self.model})")
        if not (math.isfinite(self.hard_weight) and self.hard_weight > 0):
            raise TpilError(f"--hard-weight must be a positive number, got {self.hard_weight}")
        if not (math.isfinite(self.hard_min) and self.hard_min > 0):
            raise TpilError(f"--hard-min must be a positive distance in metres, got {self.hard_min}")
        if not 0.0 <= self.color < 1.0:  # False for NaN too
            raise TpilError(f"--color must be in [0, 1) (0: off), got {self.color}")
        if self.shift < 0:
            raise TpilError(f"--shift must be 0 (off) or a positive number of pixels, got {self.shift}")

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "config") -> TrainConfig:
        """A config from JSON; an unknown key is an error naming ``source`` (a file, ``--set``)."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise TpilError(f"{source}: unknown train field(s) {', '.join(unknown)}; see `tpil train --help`")
        return cls(**d)

    def resolved(self) -> TrainConfig:
        """This config with ``precision`` and ``channels_last`` decided for the device it trains on (what a
        run records, so a run says how it was computed)."""
        device = resolve_device(self.device)
        precision = self.precision
        if precision == "auto":
            precision = "bf16" if native_bf16(device) else "fp32"
        layout = self.channels_last
        if layout == "auto":
            layout = "on" if fast_channels_last(device) else "off"
        return replace(self, precision=precision, channels_last=layout)

    @property
    def nhwc(self) -> bool:
        """The convolutions run channels-last (``channels_last`` resolved for this machine)."""
        layout = self.channels_last
        return (layout if layout != "auto" else self.resolved().channels_last) == "on"

    def model_spec(self, image_size: int) -> ModelSpec:
        return ModelSpec(
            self.model, image_size, self.h_dim, self.v_dim if self.model == "dual-ae" else 0, self.width
        )


def uses_h_groups(cfg: TrainConfig) -> bool:
    return cfg.model == "dual-ae" and cfg.v_dim > 0 and cfg.permute != "none"
