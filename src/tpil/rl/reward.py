"""Imitation rewards from one demonstration: the mathematics of every learned reward.

The frozen FPV encoder F_theta turns every agent frame into ``h^F_t``; the observation becomes ``h^F_t``
(optionally with the agent's own proprioception appended) and the reward is one of :data:`REWARDS`:

- ``paper``: ``R_t = 1[cos(h^F_t, h^E_t) >= xi_r]`` (paper section IV-D), with ``h^E_t`` the
  demonstration's code at the same timestep (its last frame past its end);
- ``cosine``: ``cos(h^F_t, h^E_t)`` itself, the same comparison without the threshold (dense);
- ``progress``: ``j*(t) / (T_E - 1) - 1`` with ``j*(t) = argmax_j cos(h^F_t, h^E_j)``, when that best
  cosine reaches ``xi_r`` (else -1): minus the share of the demonstration still ahead of the agent's
  current frame, whatever time it took to get there (in the spirit of XIRL's negative distance to the goal
  embedding). It does not assume the agent keeps the demonstration's timing, and, being at most 0, it pays
  for reaching the demonstration's end sooner (episodes end on success); a positive version paid a random
  policy for every step it lived. Without the ``xi_r`` gate PPO found frames whose *nearest* demonstration
  frame was the last one at cosine 0.8 (the hand pulled back from the cube, high above the tray), and
  collected nearly the whole reward without touching the cube (docs/imitation.md);
- ``ordered``: ``p_t / (T_E - 1) - 1`` with a pointer ``p_t`` into the demonstration that only moves
  forward: the agent's frame is compared with the demonstration frames ``p_{t-1} .. p_{t-1} + window`` and
  the pointer moves to the nearest of them (best cosine) when that cosine reaches ``xi_r``; otherwise the
  pointer holds and the step earns -1 (off the demonstration, as in ``progress``). The pointer starts at
  the demonstration's first frame with every episode, so the reward pays for covering the demonstration
  in order, at most ``window`` frames a step: a frame that looks like the demonstration's end earns
  nothing until the frames before it have been shown. Its fraction ``p_t / (T_E - 1)`` is appended to the
  policy's observation, which keeps the reward Markov in what the policy sees. Two options change its
  rules (``--advance furthest``: the pointer moves to the furthest frame of its window that passes the
  gate; ``--off-gate hold``: a frame that fails the gate is paid the pointer's own value instead of -1);
- ``orca``: ORCA's ordered coverage (Huey et al., ICML 2025): with ``p[i, j] = exp(-(1 - cos(h^F_i,
  h^E_j)) / tau)``, ``covered[i, j] = max(covered[i-1, j], covered[i, j-1] p[i, j])`` (nothing covered
  before the first step, the frame before the demonstration always covered), and the last frame
  ``covered[i, T-1] = covered[i, T-2] p[i, T-1]``; the reward of step ``i`` is ``covered[i, T-1]``, the
  probability that the demonstration has been covered in order and the agent stands at its end. Row ``i``
  needs only row ``i - 1`` and the current frame, so it is computed online, the row being the reward's
  state; the mean of the row (the expected share of the demonstration covered) is appended to the policy's
  observation;
- ``goal``: ``-|u(h^F_t) - g| / |u(h^E_0) - g|`` with ``u`` the unit-norm code and ``g`` the mean unit code
  of the demonstration's last :data:`GOAL_FRAMES` frames: XIRL's distance to the goal embedding, normalised
  by this demonstration's own start-to-goal distance (0 at the goal, -1 as far as the demonstration's start);
- ``env``: the env's own dense reward (privileged): the ceiling, not imitation.

Stable-Baselines3's wrapper that applies them to an env's frames is :mod:`tpil.rl.wrapper`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from tpil.errors import TpilError
from tpil.rl.registry import (
    ADVANCES,
    EPISODIC,
    LEARNED_REWARDS,
    OFF_GATES,
    ORCA_TAU,
    ORDERED_WINDOW,
    REWARDS,
    STATEFUL,
    THRESHOLDED,
)
from tpil.rl.sequence import ot_rewards

Encoder = Callable[[np.ndarray], np.ndarray]  # uint8 (N, H, W, 3) -> float32 (N, D)
GOAL_FRAMES = 3  # the demonstration's frames averaged into the goal code of the ``goal`` reward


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


class DemoReward:
    """One of the learned rewards of :data:`LEARNED_REWARDS`, computed from the demonstration's codes.

    :param kind: ``paper``, ``cosine``, ``progress``, ``ordered`` or ``goal``.
    :param demo_h: (T, D) the demonstration's state codes.
    :param xi_r: the threshold of ``paper`` and the gate of ``progress`` and ``ordered`` (required for them).
    :param window: ``ordered``: how many demonstration frames past the pointer a step may reach (1 to T).
    :param frame_gates: ``ordered``: one gate per demonstration frame (T,) instead of ``xi_r`` for all
        (``--gate per-frame``, :func:`tpil.rl.demo.calibrate_frame_gates`).
    :param advance: ``ordered``: where a gated step moves the pointer: ``nearest`` (the window's frame of the
        best cosine) or ``furthest`` (the window's furthest frame that passes the gate).
    :param off_gate: ``ordered``: what a step whose frame passes no gate earns: ``penalty`` (-1) or ``hold``
        (the pointer's own value, ``p / (T_E - 1) - 1``).
    :param tau: ``orca``: the temperature of ``p = exp(-(1 - cos) / tau)`` (> 0).
    """

    def __init__(
        self,
        kind: str,
        demo_h: np.ndarray,
        xi_r: float | None = None,
        window: int = ORDERED_WINDOW,
        frame_gates: np.ndarray | None = None,
        advance: str = "nearest",
        off_gate: str = "penalty",
        tau: float = ORCA_TAU,
    ) -> None:
        if kind not in LEARNED_REWARDS:
            raise TpilError(f"--reward must be one of {', '.join(REWARDS)}, got {kind!r}")
        if kind in THRESHOLDED and xi_r is None:
            raise ValueError(f"the {kind} reward needs xi_r")
        self.kind = kind
        self.demo_h = np.asarray(demo_h, dtype=np.float32)
        self.xi_r = None if xi_r is None else float(xi_r)
        if advance not in ADVANCES or off_gate not in OFF_GATES or not (math.isfinite(tau) and tau > 0):
            raise ValueError(f"advance={advance!r}, off_gate={off_gate!r}, tau={tau!r} out of range")
        self.advance, self.off_gate, self.tau = advance, off_gate, float(tau)
        if kind in ("progress", "ordered", "orca", "goal") and len(self.demo_h) < 2:
            raise TpilError(f"the demonstration has {len(self.demo_h)} frame(s); {kind} needs at least 2")
        if kind == "ordered" and not 1 <= window <= len(self.demo_h):
            raise TpilError(f"--window must be in [1, {len(self.demo_h)}] (the demonstration's length) for "
                            f"the ordered reward, got {window}")  # fmt: skip
        self.window = int(window)
        self.frame_gates = None if frame_gates is None else np.asarray(frame_gates, dtype=np.float64)
        if self.frame_gates is not None and self.frame_gates.shape != (len(self.demo_h),):
            raise ValueError(
                f"frame_gates must have one gate per demonstration frame, got {self.frame_gates.shape}"
            )
        self.goal = unit(self.demo_h[-GOAL_FRAMES:]).mean(axis=0)
        self.goal_scale = max(float(np.linalg.norm(unit(self.demo_h[:1])[0] - self.goal)), 1e-6)

    def reference(self, t: np.ndarray) -> np.ndarray:
        """The demonstration's code at timestep ``t`` (its last one past its end)."""
        return self.demo_h[np.minimum(np.asarray(t), len(self.demo_h) - 1)]

    @property
    def episodic(self) -> bool:
        """Whether the reward is known only when the episode ends (``ot``, ``temporal-ot``)."""
        return self.kind in EPISODIC

    @property
    def stateful(self) -> bool:
        """Whether the reward carries a state from step to step (``ordered``'s pointer, ``orca``'s coverage
        row): see :meth:`step`."""
        return self.kind in STATEFUL

    def initial_state(self, n: int) -> np.ndarray:
        """The state of ``n`` episodes at their reset: pointers (n,) at 0, or coverage rows (n, T) at 0."""
        if self.kind == "orca":
            return np.zeros((n, len(self.demo_h)), dtype=np.float64)
        return np.zeros(n, dtype=np.int64)

    def step(self, h: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A stateful reward's step: codes ``h`` (N, D) and states (N, ...) -> (rewards (N,), new states)."""
        if self.kind == "orca":
            return self.orca(h, state)
        return self.ordered(h, state)

    def fraction(self, state: np.ndarray) -> np.ndarray:
        """How far along the demonstration each state is, in [0, 1] (N,): the pointer's fraction, or the
        mean of the coverage row (the expected share covered). Appended to the policy's observation."""
        if self.kind == "orca":
            return np.asarray(state, dtype=np.float64).mean(axis=1)
        return np.asarray(state, dtype=np.float64) / max(len(self.demo_h) - 1, 1)

    def orca(self, h: np.ndarray, covered: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The ``orca`` reward of codes ``h`` (N, D) for coverage rows ``covered`` (N, T) of the step before
        (zeros at a reset): ``(rewards (N,) float32, new rows (N, T) float64)``. The row is computed left to
        right: ``new[j] = max(covered[j], new[j - 1] p[j])`` with ``new[-1] = 1``, and the last entry is
        ``new[T-2] p[T-1]`` (ORCA's final frame must be occupied now, not in the past)."""
        p = np.exp(-(1.0 - cosine_matrix(h, self.demo_h)) / self.tau)
        covered = np.asarray(covered, dtype=np.float64)
        new = np.empty_like(p)
        left = np.ones(len(h), dtype=np.float64)
        last = len(self.demo_h) - 1
        for j in range(last):
            left = np.maximum(covered[:, j], left * p[:, j])
            new[:, j] = left
        new[:, last] = left * p[:, last]
        return new[:, last].astype(np.float32), new

    def ordered(self, h: np.ndarray, pointer: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The ``ordered`` reward of codes ``h`` (N, D) for pointers ``pointer`` (N,) (demonstration frame
        indices, 0 at an episode's reset): ``(rewards (N,) float32, new pointers (N,) int64)``."""
        assert self.xi_r is not None
        pointer = np.asarray(pointer, dtype=np.int64)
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

    def __call__(self, h: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rewards (N,) float32 of codes ``h`` (N, D) at timesteps ``t`` (N,), and the time-indexed
        cosines (N,) (logged for every kind). Not for ``ordered`` and ``orca``, whose rewards need their
        state (:meth:`step`)."""
        if self.stateful:
            raise ValueError(f"the {self.kind} reward needs its state (the pointer, the coverage row): call "
                             "DemoReward.step")  # fmt: skip
        if self.episodic:
            raise ValueError(
                f"the {self.kind} reward is known when the episode ends: call DemoReward.episode"
            )
        cos = cosine(h, self.reference(t))
        if self.kind == "paper":
            assert self.xi_r is not None
            return (cos >= self.xi_r).astype(np.float32), cos
        if self.kind == "cosine":
            return cos.astype(np.float32), cos
        if self.kind == "goal":
            dist = np.linalg.norm(unit(h) - self.goal, axis=-1) / self.goal_scale
            return (-dist).astype(np.float32), cos
        assert self.xi_r is not None
        sims = cosine_matrix(h, self.demo_h)
        nearest = sims.argmax(axis=1)
        progress = nearest / max(len(self.demo_h) - 1, 1) - 1.0
        gated = np.where(sims.max(axis=1) >= self.xi_r, progress, -1.0)
        return gated.astype(np.float32), cos

    def episode(self, h: np.ndarray) -> np.ndarray:
        """Rewards of one episode from its codes (T' + 1, D), the reset frame first: frame ``k`` is the
        one after step ``k``, so the T' rewards are those the wrapper pays for frames 1..T'."""
        if self.episodic:
            return ot_rewards(h[1:], self.demo_h, self.kind)
        if not self.stateful:
            return self(h[1:], np.arange(1, len(h)))[0]
        return self.state_path(h)[0]

    def absorbing(self, h_last: np.ndarray, state: Any, reward: float, t: int, horizon: int, gamma: float
                  ) -> float:  # fmt: skip
        """What staying in an episode's final state (codes ``h_last`` (D,), the step's ``reward``, the
        pointer it left) from step ``t`` until ``horizon`` would earn, discounted: the final frame repeats,
        and the reward's own rule judges each repeat. For a frame-level reward that is ``reward`` every
        step (:func:`absorbing_bonus`); for a stateful reward the state (``state``: the one the step left)
        follows its rule: ``ordered``'s pointer keeps moving through its window until the final frame is
        nearest to where it stands (a success whose frame looks like the demonstration's later frames is
        paid as reaching them: the demonstration runs on past the moment the env ends the episode), and
        ``orca``'s coverage row is updated with the same frame again."""
        if not self.stateful:
            return absorbing_bonus(reward, t, horizon, gamma)
        p = np.asarray(state)[None]
        total, discount = 0.0, 1.0
        for _ in range(max(horizon - t, 0)):
            r, p = self.step(h_last[None], p)
            discount *= gamma
            total += discount * float(r[0])
        return total

    def state_path(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A stateful reward: the T' rewards of an episode's codes (T' + 1, D), reset frame first, and the
        state after each step (T', ...): the state starts at :meth:`initial_state` on the reset frame."""
        state = self.initial_state(1)
        rewards, states = [], []
        for k in range(1, len(h)):
            r, state = self.step(h[k : k + 1], state)
            rewards.append(float(r[0]))
            states.append(state[0])
        empty = self.initial_state(0)
        return np.asarray(rewards, dtype=np.float32), np.stack(states) if states else empty

    def pointer_path(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``ordered``: the T' rewards of an episode's codes (T' + 1, D), reset frame first, and the
        pointer after each step (T',): the pointer starts at 0 on the reset frame."""
        if self.kind != "ordered":
            raise ValueError(f"the {self.kind} reward has no pointer: call DemoReward.state_path")
        return self.state_path(h)


def absorbing_bonus(reward: float, t: int, horizon: int, gamma: float) -> float:
    """What staying in the final state of an episode that terminated at step ``t`` would earn until
    ``horizon``: ``reward * (gamma + ... + gamma^(horizon - t))`` (0 when ``t >= horizon``)."""
    left = horizon - t
    return float(reward * gamma * (1.0 - gamma**left) / (1.0 - gamma)) if left > 0 else 0.0
