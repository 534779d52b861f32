"""The learned rewards from one demonstration, as strategies of one interface (:class:`Reward`: a state
per episode, one step from it, one whole episode): frame-level (:mod:`.frame`: paper, cosine, progress,
goal), a place in the demonstration (:mod:`.pointer`: ordered, orca) and episodic (:mod:`.episodic`: ot,
temporal-ot). :func:`make_reward` builds any of them by name, :func:`build_reward` from a command's
config; nothing else constructs one. Stable-Baselines3's wrapper that pays them is
:mod:`tpil.rl.wrapper`."""

from __future__ import annotations

from typing import Any

import numpy as np

from tpil.errors import TpilError
from tpil.rl.registry import (
    EPISODIC,
    LEARNED_REWARDS,
    ORCA_TAU,
    ORDERED_WINDOW,
    OT_PACE,
    REWARDS,
    THRESHOLDED,
    reward_options,
)
from tpil.rl.rewards.base import Encoder, Reward, absorbing_bonus, cosine, cosine_matrix, unit
from tpil.rl.rewards.episodic import EpisodeReward
from tpil.rl.rewards.frame import GOAL_FRAMES, FrameReward
from tpil.rl.rewards.pointer import OrcaReward, OrderedReward

__all__ = ["GOAL_FRAMES", "Encoder", "EpisodeReward", "FrameReward", "OrcaReward", "OrderedReward",
           "Reward", "absorbing_bonus", "build_reward", "cosine", "cosine_matrix", "make_reward",
           "unit"]  # fmt: skip

AT_LEAST_TWO = ("progress", "ordered", "orca", "goal")  # rewards that need a demonstration of 2+ frames


def make_reward(kind: str, demo_h: np.ndarray, xi_r: float | None = None, *, window: int = ORDERED_WINDOW,
                frame_gates: np.ndarray | None = None, advance: str = "nearest", off_gate: str = "penalty",
                tau: float = ORCA_TAU, pace: str = OT_PACE) -> Reward:  # fmt: skip
    """The reward ``kind`` of :data:`~tpil.rl.registry.LEARNED_REWARDS` on the demonstration's codes
    ``demo_h`` (T, D). ``xi_r``: the threshold of ``paper`` and the gate of ``progress`` and ``ordered``
    (required for them); ``window``, ``frame_gates``, ``advance`` and ``off_gate``: ``ordered``'s
    (:class:`OrderedReward`); ``tau``: ``orca``'s (:class:`OrcaReward`); ``pace``: ``ot``'s and
    ``temporal-ot``'s (:class:`EpisodeReward`)."""
    if kind not in LEARNED_REWARDS:
        raise TpilError(f"--reward must be one of {', '.join(REWARDS)}, got {kind!r}")
    if kind in THRESHOLDED and xi_r is None:
        raise ValueError(f"the {kind} reward needs xi_r")
    if kind in AT_LEAST_TWO and len(demo_h) < 2:
        raise TpilError(f"the demonstration has {len(demo_h)} frame(s); {kind} needs at least 2")
    if kind == "ordered":
        assert xi_r is not None
        return OrderedReward(demo_h, xi_r, window, frame_gates, advance, off_gate)
    if kind == "orca":
        return OrcaReward(demo_h, tau)
    if kind in EPISODIC:
        return EpisodeReward(kind, demo_h, pace)
    return FrameReward(kind, demo_h, xi_r)


def build_reward(cfg: Any, demo_h: np.ndarray, xi_r: float | None, frame_gates: np.ndarray | None = None,
                 kind: str | None = None) -> Reward | None:  # fmt: skip
    """The reward a resolved command config (imitate's, the reward check's, a run's recorded one) gives
    for this demonstration: ``kind`` (default ``cfg.reward``; None for ``env``, the env's own) with the
    config's options (:func:`~tpil.rl.registry.reward_options`), ``xi_r`` where the reward is gated and
    ``frame_gates`` where it is ``ordered``."""
    kind = kind or cfg.reward
    if kind == "env":
        return None
    gates = frame_gates if kind == "ordered" else None
    return make_reward(kind, demo_h, xi_r if kind in THRESHOLDED else None, frame_gates=gates,
                       **reward_options(cfg))  # fmt: skip
