"""What every learned reward of tpil is: a strategy with a state, one step from that state and one whole
episode (:class:`Reward`), and the cosines they are made of.

Every reward carries a state per episode: a frame-level reward its timestep, the ordered reward its pointer,
ORCA's coverage its row, an episodic reward its timestep (it pays when the episode ends). The SB3 wrapper
(:mod:`tpil.rl.wrapper`) and the reward check call the same two methods on all of them, :meth:`Reward.step`
and :meth:`Reward.episode`, and read three capabilities: :attr:`Reward.paid_at_end`,
:attr:`Reward.observed` (its :meth:`Reward.fraction` joins the policy's observation) and
:meth:`Reward.info`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

Encoder = Callable[[np.ndarray], np.ndarray]  # uint8 (N, H, W, 3) -> float32 (N, D)


def unit(h: np.ndarray) -> np.ndarray:
    """Rows of ``h`` scaled to unit length (a zero row stays zero)."""
    h = np.asarray(h, dtype=np.float32)
    return h / np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-8)


def cosine(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cosine similarity of (N, D) and (N, D)."""
    num = (a * b).sum(axis=1)
    den = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    return np.asarray(num / np.maximum(den, 1e-12), dtype=np.float64)


def cosine_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, D) x (M, D) -> (N, M) cosine similarities."""
    an = a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)
    bn = b / np.maximum(np.linalg.norm(b, axis=1, keepdims=True), 1e-12)
    return np.asarray(an @ bn.T, dtype=np.float64)


def absorbing_bonus(reward: float, t: int, horizon: int, gamma: float) -> float:
    """What staying in the final state of an episode that terminated at step ``t`` would earn until
    ``horizon``: ``reward * (gamma + ... + gamma^(horizon - t))`` (0 when ``t >= horizon``)."""
    left = horizon - t
    return float(reward * gamma * (1.0 - gamma**left) / (1.0 - gamma)) if left > 0 else 0.0


class Reward:
    """A learned reward from one demonstration's codes ``demo_h`` (T, D).

    The default state is the episode's timestep (N,) int64, 0 at the reset frame; subclasses with another
    state override :meth:`initial_state`. Frame ``k`` of an episode is the one after step ``k``."""

    paid_at_end = False  # known only when the episode ends (ot, temporal-ot): the wrapper relabels then
    observed = False  # its fraction of the demonstration joins the policy's observation (a Markov reward)

    def __init__(self, kind: str, demo_h: np.ndarray) -> None:
        self.kind = kind
        self.demo_h = np.asarray(demo_h, dtype=np.float32)

    def initial_state(self, n: int) -> np.ndarray:
        """The state of ``n`` episodes at their reset frame."""
        return np.zeros(n, dtype=np.int64)

    def step(self, h: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Codes ``h`` (N, D) of the frames after a step, and each episode's state before it: the step's
        rewards (N,) float32 and the states after it."""
        raise NotImplementedError

    def state_path(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The T' rewards of one episode's codes (T' + 1, D), reset frame first, stepped from
        :meth:`initial_state`, and the state after each step (T', ...)."""
        state = self.initial_state(1)
        rewards, states = [], []
        for k in range(1, len(h)):
            r, state = self.step(h[k : k + 1], state)
            rewards.append(float(r[0]))
            states.append(state[0])
        empty = self.initial_state(0)
        return np.asarray(rewards, dtype=np.float32), np.stack(states) if states else empty

    def episode(self, h: np.ndarray) -> np.ndarray:
        """The T' rewards of one episode's codes (T' + 1, D), reset frame first."""
        return self.state_path(h)[0]

    def fraction(self, state: np.ndarray) -> np.ndarray:
        """How far along the demonstration each state is, in [0, 1] (N,) (:attr:`observed` rewards)."""
        raise NotImplementedError(f"the {self.kind} reward keeps no place in the demonstration")

    def info(self, state: np.ndarray) -> dict[str, Any]:
        """What one episode's state (after a step) adds to the step's ``info`` for the logs."""
        return {}

    def absorbing(self, h_last: np.ndarray, state: Any, reward: float, t: int, horizon: int, gamma: float
                  ) -> float:  # fmt: skip
        """What staying in an episode's final state (codes ``h_last`` (D,), the final step's ``reward`` and
        the ``state`` it left) from step ``t`` until ``horizon`` would earn, discounted. By default the
        final step's reward every step (:func:`absorbing_bonus`)."""
        return absorbing_bonus(reward, t, horizon, gamma)
