"""The Stable-Baselines3 ``VecEnvWrapper`` that turns an env's FPV frames into state codes and pays a learned
reward (a :class:`tpil.rl.rewards.Reward`) or the env's own.

It calls every reward the same way (:meth:`~tpil.rl.rewards.Reward.step` from each env's state,
:meth:`~tpil.rl.rewards.Reward.episode` for a reward paid at the episode's end) and never asks which reward
it is. The env's own reward stays in ``info["env_reward"]``; ``is_success`` and ``continuous_reward`` pass
through.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from tpil.errors import TpilError
from tpil.rl.rewards import Encoder, FrameReward, Reward


def _codes(obs: np.ndarray) -> np.ndarray:
    """The identity encoder: observations that are state codes already."""
    return np.asarray(obs, dtype=np.float32)


class EmbeddingReward(VecEnvWrapper):
    """Replace image observations by the state code and the reward by a learned :class:`Reward` (or keep
    the env's reward, ``reward=None``: the ceiling on the same observation).

    :param venv: vectorized env whose observations are FPV images (N, H, W, 3) uint8.
    :param encoder: the frozen F_theta, batched; ``None``: the observations are codes already (the
        workers encoded them, ``--encode workers``).
    :param reward: the learned reward, or ``None`` for the env's own.
    :param demo_h: (T, D) the demonstration's codes (kept for logging the time-indexed cosine).
    :param proprio: append ``info["proprio"]`` (the agent's own hand position and gripper) to ``h``.
    :param absorbing: ``(gamma, horizon)``: an episode that *terminates* (the env ends it on success, not
        the time limit) at step ``t`` is paid as if the agent stayed in its final state until ``horizon``
        (:meth:`Reward.absorbing`). Without it an early success would forfeit the reward the remaining
        steps pay, and a learned reward that pays for looking like the demonstration would teach the agent
        to avoid finishing.
    """

    def __init__(
        self,
        venv: VecEnv,
        encoder: Encoder | None,
        reward: Reward | None,
        demo_h: np.ndarray,
        proprio: bool = False,
        absorbing: tuple[float, int] | None = None,
    ) -> None:
        self.encoder: Encoder = encoder if encoder is not None else _codes
        self.absorbing = absorbing
        self.reward = reward
        self.cosine = FrameReward("cosine", demo_h)  # the time-indexed cosine, logged for every reward
        self.proprio = proprio
        self.proprio_dim = 0
        if proprio:
            venv.reset()
            first = venv.reset_infos[0].get("proprio")
            if first is None:
                raise TpilError("--obs h+proprio: this environment reports no proprioception")
            self.proprio_dim = int(np.asarray(first).size)
        observed = reward is not None and reward.observed
        d = int(np.asarray(demo_h).shape[1]) + self.proprio_dim + int(observed)
        obs_space = spaces.Box(-np.inf, np.inf, (d,), dtype=np.float32)
        super().__init__(venv, observation_space=obs_space)
        self.t = np.zeros(self.num_envs, dtype=np.int64)
        self.state = None if reward is None else reward.initial_state(self.num_envs)
        self.codes: list[list[np.ndarray]] = [[] for _ in range(self.num_envs)]  # since each env's reset

    def _observe(self, h: np.ndarray, infos: list[dict[str, Any]], state: np.ndarray | None) -> np.ndarray:
        """The policy's observation: ``h``, then the proprioception, then an observed reward's fraction of
        the demonstration (:meth:`Reward.fraction`; each when it applies)."""
        parts = [h]
        if self.proprio:
            parts.append(np.stack([np.asarray(info["proprio"], dtype=np.float32) for info in infos]))
        if self.reward is not None and self.reward.observed:
            assert state is not None
            parts.append(self.reward.fraction(state).astype(np.float32)[:, None])
        return np.concatenate(parts, axis=1) if len(parts) > 1 else h

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self.t[:] = 0
        if self.reward is not None:
            self.state = self.reward.initial_state(self.num_envs)
        h = self.encoder(np.asarray(obs))
        self.codes = [[h[i]] for i in range(self.num_envs)]
        return self._observe(h, self.venv.reset_infos, self.state)

    def episode_so_far(self, i: int) -> np.ndarray:
        """A reward paid at the episode's end: the per-step rewards of env ``i``'s unfinished episode, from
        its codes so far (a rollout that ends mid-episode is paid these; the episode's end relabels the
        steps after)."""
        assert self.reward is not None
        if len(self.codes[i]) < 2:
            return np.zeros(0, dtype=np.float32)
        return self.reward.episode(np.stack(self.codes[i]))

    def _restart(self, obs: np.ndarray, done_idx: np.ndarray, new_obs: np.ndarray, infos: list[dict[str, Any]]
                 ) -> np.ndarray:  # fmt: skip
        """The finished envs' episodes start again: their final observation goes to ``terminal_observation``,
        the reset frame's (its code, a fresh reward state) takes its place."""
        new_obs = new_obs.copy()
        reset_h = self.encoder(obs[done_idx])
        reset_infos = [self.venv.reset_infos[i] for i in done_idx]
        fresh = None if self.reward is None else self.reward.initial_state(len(done_idx))
        reset_obs = self._observe(reset_h, reset_infos, fresh)
        for k, i in enumerate(done_idx):
            infos[i]["terminal_observation"] = new_obs[i].copy()
            new_obs[i] = reset_obs[k]
            self.codes[i] = [reset_h[k]]
        self.t[done_idx] = 0
        if self.state is not None and fresh is not None:
            self.state[done_idx] = fresh
        return new_obs

    def _pay_ends(self, h: np.ndarray, stepped: np.ndarray, learned: np.ndarray, rewards: np.ndarray,
                  done_idx: np.ndarray, infos: list[dict[str, Any]]) -> dict[int, np.ndarray]:  # fmt: skip
        """The finished episodes' payments, in place in ``rewards`` (and ``learned``): a reward paid at the
        end pays the whole episode's rewards (returned per env, for relabelling); a terminated episode
        earns its absorbing tail (:meth:`Reward.absorbing`)."""
        assert self.reward is not None
        per_episode: dict[int, np.ndarray] = {}
        for i in map(int, done_idx):
            ends = self.absorbing is not None and not infos[i].get("TimeLimit.truncated", False)
            if self.reward.paid_at_end:
                per_step = self.reward.episode(np.stack(self.codes[i]))
                learned[i] = float(per_step.sum())
                if ends:
                    assert self.absorbing is not None
                    gamma, horizon = self.absorbing
                    per_step[-1] += self.reward.absorbing(h[i], stepped[i], float(per_step[-1]),
                                                          int(self.t[i]), horizon, gamma)  # fmt: skip
                per_episode[i] = per_step
                rewards[i] = float(per_step.sum())
            elif ends:
                assert self.absorbing is not None
                gamma, horizon = self.absorbing
                rewards[i] += self.reward.absorbing(h[i], stepped[i], float(learned[i]), int(self.t[i]),
                                                    horizon, gamma)  # fmt: skip
        return per_episode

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
        cos = self.cosine.at(h, self.t)[1]
        episode_rewards: dict[int, np.ndarray] = {}
        if self.reward is None:  # the env's own reward; the cosine is logged as the learned one
            learned = cos.astype(np.float32)
            rewards = np.asarray(env_rewards, dtype=np.float32).copy()
            stepped = None
        else:
            assert self.state is not None
            learned, self.state = self.reward.step(h, self.state)
            stepped = self.state.copy()  # where this step left each env, before any reset
            if self.reward.paid_at_end:
                for e in range(self.num_envs):
                    self.codes[e].append(h[e])
            rewards = learned.copy()
            episode_rewards = self._pay_ends(h, stepped, learned, rewards, done_idx, list(infos))
        new_obs = self._observe(h, list(infos), self.state)
        if len(done_idx):
            new_obs = self._restart(np.asarray(obs), done_idx, new_obs, infos)
        for j, info in enumerate(infos):
            info["env_reward"] = float(env_rewards[j])
            info["learned_reward"] = float(learned[j])
            info["cosine"] = float(cos[j])
            if stepped is not None and self.reward is not None:
                info.update(self.reward.info(stepped[j]))
            if j in episode_rewards:  # the finished episode's per-step rewards, for relabelling
                info["episode_rewards"] = episode_rewards[j]
        return new_obs, rewards.astype(np.float32), dones, infos
