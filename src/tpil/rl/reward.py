"""The learned imitation reward (paper section IV-D) as a batched Stable-Baselines3 ``VecEnvWrapper``.

The frozen FPV encoder F_theta turns every agent frame into ``h^F_t``; the observation becomes ``h^F_t``
and the reward ``R_t = 1 if cos(h^F_t, h^E_t) >= xi_r else 0``, with ``h^E_t`` the demonstration's state
code at the same timestep (its last frame past its end). The env's own reward stays in
``info["env_reward"]``; ``is_success`` and ``continuous_reward`` pass through.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

Encoder = Callable[[np.ndarray], np.ndarray]  # uint8 (N, H, W, 3) -> float32 (N, D)


def cosine(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cosine similarity of (N, D) and (N, D)."""
    num = (a * b).sum(axis=1)
    den = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    return np.asarray(num / np.maximum(den, 1e-12), dtype=np.float64)


class EmbeddingReward(VecEnvWrapper):
    """Replace image observations by the state code and the reward by the thresholded cosine.

    :param venv: vectorized env whose observations are FPV images (N, H, W, 3) uint8.
    :param encoder: the frozen F_theta, batched.
    :param demo_h: (T, D) the expert's state codes, one per timestep of the demonstration.
    :param xi_r: cosine threshold.
    """

    def __init__(self, venv: VecEnv, encoder: Encoder, demo_h: np.ndarray, xi_r: float) -> None:
        self.encoder = encoder
        self.demo_h = np.asarray(demo_h, dtype=np.float32)
        self.xi_r = float(xi_r)
        d = self.demo_h.shape[1]
        obs_space = spaces.Box(-np.inf, np.inf, (d,), dtype=np.float32)
        super().__init__(venv, observation_space=obs_space)
        self.t = np.zeros(self.num_envs, dtype=np.int64)

    def _ref(self, t: np.ndarray) -> np.ndarray:
        return self.demo_h[np.minimum(t, len(self.demo_h) - 1)]

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self.t[:] = 0
        return self.encoder(np.asarray(obs))

    def step_wait(self) -> VecEnvStepReturn:
        obs, env_rewards, dones, infos = self.venv.step_wait()
        self.t += 1
        frames = np.asarray(obs)
        done_idx = np.flatnonzero(dones)
        if len(done_idx):  # the reward of a final step is judged on the final frame, not the reset one
            frames = frames.copy()
            for i in done_idx:
                frames[i] = infos[i]["terminal_observation"]
        h = self.encoder(frames)
        cos = cosine(h, self._ref(self.t))
        rewards = (cos >= self.xi_r).astype(np.float32)
        new_obs = h
        if len(done_idx):
            new_obs = h.copy()
            reset_h = self.encoder(np.asarray(obs)[done_idx])
            for k, i in enumerate(done_idx):
                infos[i]["terminal_observation"] = h[i].copy()
                new_obs[i] = reset_h[k]
            self.t[done_idx] = 0
        for j, info in enumerate(infos):
            info["env_reward"] = float(env_rewards[j])
            info["learned_reward"] = float(rewards[j])
            info["cosine"] = float(cos[j])
        return new_obs, rewards, dones, infos

    def get_config(self) -> dict[str, Any]:
        return {"xi_r": self.xi_r, "demo_length": int(len(self.demo_h)), "h_dim": int(self.demo_h.shape[1])}
