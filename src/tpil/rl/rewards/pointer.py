"""Rewards that keep a place in the demonstration from step to step: ``ordered`` and ``orca``.

- ``ordered``: ``p_t / (T_E - 1) - 1`` with a pointer ``p_t`` into the demonstration that only moves
  forward: the agent's frame is compared with the demonstration frames ``p_{t-1} .. p_{t-1} + window``, and
  when one passes the gate ``xi_r`` the pointer moves there (``--advance nearest``: the window's frame of
  the best cosine; ``furthest``: the window's furthest frame that passes). Otherwise the pointer holds and
  the step earns -1 (``--off-gate penalty``, off the demonstration as in ``progress``) or the pointer's own
  value (``hold``). The pointer starts at the demonstration's first frame with every episode, so the reward
  pays for covering the demonstration in order, at most ``window`` frames a step: a frame that looks like
  the demonstration's end earns nothing until the frames before it have been shown. Its fraction
  ``p_t / (T_E - 1)`` is appended to the policy's observation, which keeps the reward Markov in what the
  policy sees.
- ``orca``: ORCA's ordered coverage (Huey et al., ICML 2025): with ``p[i, j] = exp(-(1 - cos(h^F_i,
  h^E_j)) / tau)``, ``covered[i, j] = max(covered[i-1, j], covered[i, j-1] p[i, j])`` (nothing covered
  before the first step, the frame before the demonstration always covered), and the last frame
  ``covered[i, T-1] = covered[i, T-2] p[i, T-1]``; the reward of step ``i`` is ``covered[i, T-1]``, the
  probability that the demonstration has been covered in order and the agent stands at its end. Row ``i``
  needs only row ``i - 1`` and the current frame, so it is computed online, the row being the reward's
  state; the mean of the row (the expected share of the demonstration covered) is appended to the policy's
  observation.

A success that ends the episode early is paid as if its final frame repeated until the horizon, judged by
the reward's own rule (:meth:`PlaceReward.absorbing`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tpil.errors import TpilError
from tpil.rl.registry import ADVANCES, OFF_GATES, ORCA_TAU, ORDERED_WINDOW
from tpil.rl.rewards.base import Reward, cosine_matrix


class PlaceReward(Reward):
    """A reward whose state is a place in the demonstration, shown to the policy."""

    observed = True

    def absorbing(self, h_last: np.ndarray, state: Any, reward: float, t: int, horizon: int, gamma: float
                  ) -> float:  # fmt: skip
        """The final frame repeats and the state follows the reward's rule: ``ordered``'s pointer keeps
        moving through its window while the final frame passes (a success whose frame looks like the
        demonstration's later frames is paid as reaching them: the demonstration runs on past the moment
        the env ends the episode), and ``orca``'s coverage row is updated with the same frame again."""
        s = np.asarray(state)[None]
        total, discount = 0.0, 1.0
        for _ in range(max(horizon - t, 0)):
            r, s = self.step(h_last[None], s)
            discount *= gamma
            total += discount * float(r[0])
        return total


class OrderedReward(PlaceReward):
    """The ordered pointer (``xi_r``: its gate, or ``frame_gates`` (T,): one per demonstration frame,
    ``--gate per-frame``; ``window``: frames past the pointer a step may reach, 1 to T)."""

    def __init__(self, demo_h: np.ndarray, xi_r: float, window: int = ORDERED_WINDOW,
                 frame_gates: np.ndarray | None = None, advance: str = "nearest", off_gate: str = "penalty"
                 ) -> None:  # fmt: skip
        super().__init__("ordered", demo_h)
        if not 1 <= window <= len(self.demo_h):
            raise TpilError(f"--window must be in [1, {len(self.demo_h)}] (the demonstration's length) for "
                            f"the ordered reward, got {window}")  # fmt: skip
        if advance not in ADVANCES or off_gate not in OFF_GATES:
            raise ValueError(f"advance={advance!r}, off_gate={off_gate!r} out of range")
        self.xi_r, self.window, self.advance, self.off_gate = float(xi_r), int(window), advance, off_gate
        self.frame_gates = None if frame_gates is None else np.asarray(frame_gates, dtype=np.float64)
        if self.frame_gates is not None and self.frame_gates.shape != (len(self.demo_h),):
            raise ValueError(
                f"frame_gates must have one gate per demonstration frame, got {self.frame_gates.shape}"
            )

    def step(self, h: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pointers ``state`` (N,) (demonstration frame indices, 0 at a reset) -> (rewards, new pointers)."""
        pointer = np.asarray(state, dtype=np.int64)
        last = len(self.demo_h) - 1
        sims = cosine_matrix(h, self.demo_h)
        j = np.arange(len(self.demo_h))
        window = (j >= pointer[:, None]) & (j <= np.minimum(pointer + self.window, last)[:, None])
        masked = np.where(window, sims, -np.inf)
        if self.advance == "furthest":  # the furthest frame of the window whose own gate its cosine passes
            gates = self.xi_r if self.frame_gates is None else self.frame_gates[None, :]
            passing = masked >= gates
            on = passing.any(axis=1)
            target = np.where(on, last - np.argmax(passing[:, ::-1], axis=1), pointer)
        else:
            target = masked.argmax(axis=1)
            gate = self.xi_r if self.frame_gates is None else self.frame_gates[target]
            on = masked[np.arange(len(h)), target] >= gate
        new = np.where(on, target, pointer)
        held = new / last - 1.0 if self.off_gate == "hold" else -1.0
        rewards = np.where(on, new / last - 1.0, held)
        return rewards.astype(np.float32), new.astype(np.int64)

    def pointer_path(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The T' rewards of an episode's codes (T' + 1, D), reset frame first, and the pointer after each
        step (T',)."""
        return self.state_path(h)

    def fraction(self, state: np.ndarray) -> np.ndarray:
        return np.asarray(state, dtype=np.float64) / max(len(self.demo_h) - 1, 1)

    def info(self, state: np.ndarray) -> dict[str, Any]:
        return {"pointer": int(state), "demo_fraction": float(self.fraction(np.asarray(state)[None])[0])}


class OrcaReward(PlaceReward):
    """ORCA's ordered coverage at temperature ``tau`` (> 0)."""

    def __init__(self, demo_h: np.ndarray, tau: float = ORCA_TAU) -> None:
        super().__init__("orca", demo_h)
        if not (math.isfinite(tau) and tau > 0):
            raise ValueError(f"tau={tau!r} out of range")
        self.tau = float(tau)

    def initial_state(self, n: int) -> np.ndarray:
        """Coverage rows (n, T), nothing covered."""
        return np.zeros((n, len(self.demo_h)), dtype=np.float64)

    def step(self, h: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Coverage rows ``state`` (N, T) of the step before -> (rewards (N,) float32, new rows (N, T)).
        The row is computed left to right: ``new[j] = max(covered[j], new[j - 1] p[j])`` with
        ``new[-1] = 1``, and the last entry is ``new[T-2] p[T-1]`` (ORCA's final frame must be occupied
        now, not in the past)."""
        p = np.exp(-(1.0 - cosine_matrix(h, self.demo_h)) / self.tau)
        covered = np.asarray(state, dtype=np.float64)
        new = np.empty_like(p)
        left = np.ones(len(h), dtype=np.float64)
        last = len(self.demo_h) - 1
        for j in range(last):
            left = np.maximum(covered[:, j], left * p[:, j])
            new[:, j] = left
        new[:, last] = left * p[:, last]
        return new[:, last].astype(np.float32), new

    def fraction(self, state: np.ndarray) -> np.ndarray:
        """The mean of each coverage row: the expected share of the demonstration covered."""
        return np.asarray(state, dtype=np.float64).mean(axis=1)

    def info(self, state: np.ndarray) -> dict[str, Any]:
        return {"demo_fraction": float(self.fraction(np.asarray(state)[None])[0])}
