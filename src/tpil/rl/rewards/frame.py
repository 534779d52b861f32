"""Rewards of one frame at a time: ``paper``, ``cosine``, ``progress`` and ``goal``.

- ``paper``: ``R_t = 1[cos(h^F_t, h^E_t) >= xi_r]`` (paper section IV-D), with ``h^E_t`` the
  demonstration's code at the same timestep (its last frame past its end);
- ``cosine``: ``cos(h^F_t, h^E_t)`` itself, the same comparison without the threshold (dense);
- ``progress``: ``j*(t) / (T_E - 1) - 1`` with ``j*(t) = argmax_j cos(h^F_t, h^E_j)``, when that best
  cosine reaches ``xi_r`` (else -1): minus the share of the demonstration still ahead of the agent's
  current frame, whatever time it took to get there (in the spirit of XIRL's negative distance to the goal
  embedding). Being at most 0, it pays for reaching the demonstration's end sooner (episodes end on
  success); a positive version paid a random policy for every step it lived. Without the ``xi_r`` gate
  PPO found frames whose *nearest* demonstration frame was the last one at cosine 0.8 (the hand pulled back
  from the cube, high above the tray) and collected nearly the whole reward without touching the cube;
- ``goal``: ``-|u(h^F_t) - g| / |u(h^E_0) - g|`` with ``u`` the unit-norm code and ``g`` the mean unit code
  of the demonstration's last :data:`GOAL_FRAMES` frames: XIRL's distance to the goal embedding, normalised
  by this demonstration's own start-to-goal distance (0 at the goal, -1 as far as the demonstration's start).

Their state is the timestep: a step moves it on by one.
"""

from __future__ import annotations

import numpy as np

from tpil.rl.rewards.base import Reward, cosine, cosine_matrix, unit

GOAL_FRAMES = 3  # the demonstration's frames averaged into the goal code of the ``goal`` reward


class FrameReward(Reward):
    """``paper``, ``cosine``, ``progress`` or ``goal`` (``xi_r``: the threshold of paper, the gate of
    progress)."""

    def __init__(self, kind: str, demo_h: np.ndarray, xi_r: float | None = None) -> None:
        super().__init__(kind, demo_h)
        self.xi_r = None if xi_r is None else float(xi_r)
        self.goal = unit(self.demo_h[-GOAL_FRAMES:]).mean(axis=0)
        self.goal_scale = max(float(np.linalg.norm(unit(self.demo_h[:1])[0] - self.goal)), 1e-6)

    def reference(self, t: np.ndarray) -> np.ndarray:
        """The demonstration's code at timestep ``t`` (its last one past its end)."""
        return self.demo_h[np.minimum(np.asarray(t), len(self.demo_h) - 1)]

    def at(self, h: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rewards (N,) float32 of codes ``h`` (N, D) at timesteps ``t`` (N,), and the time-indexed
        cosines (N,)."""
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

    def step(self, h: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(state, dtype=np.int64) + 1
        return self.at(h, t)[0], t

    def state_path(self, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.arange(1, len(h), dtype=np.int64)
        return self.at(h[1:], t)[0], t
