"""Rewards known only when an episode ends: optimal transport between the episode's codes and the
demonstration's (``--reward ot``, as ROT, Haldar et al. 2022) and the same with the plan confined to a band
around the diagonal (``--reward temporal-ot``, as TemporalOT, Fu et al. 2024).

The cost of pairing the agent's frame ``i`` with the demonstration's frame ``j`` is ``1 - cos(h_i, h^E_j)``.
Entropic OT (POT's Sinkhorn, uniform weights on both sequences) gives the plan ``P``; frame ``i`` is paid
``-T' * sum_j P[i, j] C[i, j]``, minus the plan-weighted mean cost of its pairings (0 at best, -2 at
worst): the whole episode has to cover the whole demonstration, so frames that all look like its end
earn the cost of leaving its beginning uncovered. ``temporal-ot`` forbids pairs whose places in their
sequences (``i / (T' - 1)`` and ``j / (T_E - 1)``) differ by more than :data:`BAND`, which keeps the plan in
order.

An episode longer than the demonstration (one that has not ended on success, say) meets it in one of two
paces (``--pace``): ``stretch`` spreads the demonstration over the episode's length, so a 150-step episode
is compared with a 34-frame demonstration slowed five times (frames that loiter near the start then match
its early frames); ``hold`` keeps the demonstration's own pace and holds its last frame for the rest of the
episode, as TemporalOT's demonstrations and episodes share one length: the agent is paid for reaching the
demonstration's end in its time and staying there. An episode no longer than the demonstration meets it
whole in both.
"""

from __future__ import annotations

import numpy as np

from tpil.rl.rewards.base import Reward

REG = 0.05  # Sinkhorn's entropic regularisation, on costs in [0, 2] (ROT's setting)
BAND = 0.2  # temporal-ot: the largest difference in normalised time of a pair of frames
FORBIDDEN = 1e3  # the cost of a pair outside the band: no mass crosses it at REG 0.05


def cost_matrix(h: np.ndarray, demo_h: np.ndarray) -> np.ndarray:
    """(T', T_E) ``1 - cos`` of every agent frame with every demonstration frame."""
    a = np.asarray(h, dtype=np.float64)
    b = np.asarray(demo_h, dtype=np.float64)
    an = a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)
    bn = b / np.maximum(np.linalg.norm(b, axis=1, keepdims=True), 1e-12)
    return np.asarray(1.0 - an @ bn.T)


def band_mask(n: int, m: int, band: float = BAND) -> np.ndarray:
    """(n, m) True where ``|i / (n - 1) - j / (m - 1)| <= band``, the band widened to one frame of the
    shorter sequence where that is wider: the monotone coupling of the two sequences (frame ``i`` with the
    frames whose share of their sequence overlaps its own) then lies inside it, so a plan exists (checked
    for every length up to 60 by hand-rolled enumeration); a one-frame sequence pairs with every frame."""
    if n == 1 or m == 1:
        return np.ones((n, m), dtype=bool)
    ti, tj = np.arange(n) / (n - 1), np.arange(m) / (m - 1)
    width = max(band, 1.0 / (n - 1), 1.0 / (m - 1))
    return np.asarray(np.abs(ti[:, None] - tj[None, :]) <= width + 1e-12)


def transport_plan(cost: np.ndarray, mask: np.ndarray | None = None, reg: float = REG) -> np.ndarray:
    """Entropic OT plan with uniform weights (POT's Sinkhorn);
    ``mask`` False pairs cost :data:`FORBIDDEN`."""
    import ot

    n, m = cost.shape
    c = cost if mask is None else np.where(mask, cost, FORBIDDEN)
    a, b = np.full(n, 1.0 / n), np.full(m, 1.0 / m)
    # plain Sinkhorn: costs in [0, 2] at reg 0.05 keep exp(-C / reg) above 1e-18, so the log domain (30-90x
    # slower: 90-370 ms for a 40 x 28 episode, which made a temporal-ot PPO run crawl) is not needed;
    # FORBIDDEN pairs underflow to an exact 0, the mask. Stopped at 1e-7: plans within 1e-6 of the log
    # domain's at 1e-12 (4-12 ms)
    return np.asarray(ot.sinkhorn(a, b, c, reg, method="sinkhorn", numItermax=2000, stopThr=1e-7))


def paced(demo_h: np.ndarray, n: int, pace: str = "stretch") -> np.ndarray:
    """The demonstration's codes an ``n``-frame episode is transported onto: all of them, and under
    ``hold`` its last code repeated up to ``n`` frames when the episode is longer."""
    if pace == "hold" and n > len(demo_h):
        return np.concatenate([demo_h, np.repeat(demo_h[-1:], n - len(demo_h), axis=0)])
    return demo_h


def ot_rewards(h: np.ndarray, demo_h: np.ndarray, kind: str = "ot", reg: float = REG, pace: str = "stretch"
               ) -> np.ndarray:  # fmt: skip
    """The per-frame rewards (T',) of an episode's codes ``h`` (the frames after each step)."""
    cost = cost_matrix(h, paced(demo_h, len(h), pace))
    mask = band_mask(*cost.shape) if kind == "temporal-ot" else None
    plan = transport_plan(cost, mask, reg)
    return (-len(h) * (plan * cost).sum(axis=1)).astype(np.float32)


class EpisodeReward(Reward):
    """``ot`` or ``temporal-ot``: a step pays 0 and moves the timestep on; the wrapper keeps the episode's
    codes and, when it ends, pays the whole episode's rewards (:meth:`episode`) at once (a final frame
    repeated until the horizon earns the last frame's reward every step)."""

    paid_at_end = True

    def __init__(self, kind: str, demo_h: np.ndarray, pace: str = "stretch") -> None:
        super().__init__(kind, demo_h)
        self.pace = pace

    def step(self, h: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(len(h), dtype=np.float32), np.asarray(state, dtype=np.int64) + 1

    def state_path(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return ot_rewards(h[1:], self.demo_h, self.kind, pace=self.pace), np.arange(1, len(h), dtype=np.int64)
