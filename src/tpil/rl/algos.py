"""The two learners of ``tpil imitate`` (``--algo``), both Stable-Baselines3's: PPO (the paper's,
on-policy) and SAC (off-policy, Haarnoja et al. 2018), and the policy network each saves.

PPO is the default: on Panda's 40-step episodes it reaches the ceiling in 1e5 steps. SAC learns from a
replay buffer of every transition, which is what Meta-World's 150-step episodes need on a 1e5-step budget
(docs/imitation.md, "Learners")."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from gymnasium import spaces
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.sac.policies import SACPolicy

from tpil.errors import TpilError
from tpil.rl.config import ImitateConfig
from tpil.rl.presets import DEFAULT_LOG_STD_INIT


def policy_kwargs(cfg: ImitateConfig, obs_dim: int, continuous: bool) -> dict[str, Any]:
    """The policy's (and value's or Q-functions') two hidden layers, ``cfg.policy_width`` wide (0: the
    input's width); PPO's Gaussian starts at ``cfg.log_std_init`` (SAC's std is an output of its actor)."""
    width = cfg.policy_width or obs_dim
    if cfg.algo == "sac":
        return {"net_arch": {"pi": [width, width], "qf": [width, width]}}
    kw: dict[str, Any] = {"net_arch": {"pi": [width, width], "vf": [width, width]}}
    if continuous:
        kw["log_std_init"] = DEFAULT_LOG_STD_INIT if cfg.log_std_init is None else cfg.log_std_init
    return kw


def sac_gradient_steps(cfg: ImitateConfig) -> int:
    """SAC's gradient steps per vec-env step (``--gradient-steps``; default half the envs: one update per
    two transitions)."""
    return cfg.gradient_steps if cfg.gradient_steps is not None else max(1, cfg.n_envs // 2)


def _check_sac_actions(continuous: bool) -> None:
    if not continuous:
        raise TpilError("--algo sac needs continuous (Box) actions; this env's are discrete: use ppo")


def make_model(cfg: ImitateConfig, train_env: VecEnv, out: Path) -> BaseAlgorithm:
    """SB3's PPO or SAC with the settings of ``cfg`` (docs/imitation.md), logging to ``out/tb``."""
    obs_shape = train_env.observation_space.shape
    assert obs_shape is not None and cfg.gamma is not None  # imitate() resolved the env's discount
    continuous = isinstance(train_env.action_space, spaces.Box)
    common: dict[str, Any] = {
        "learning_rate": cfg.learning_rate,
        "gamma": cfg.gamma,
        "policy_kwargs": policy_kwargs(cfg, int(obs_shape[0]), continuous),
        "tensorboard_log": str(out / "tb"),
        "seed": cfg.seed,
        "device": "cpu",
        "verbose": 0,
    }
    if cfg.algo == "sac":
        _check_sac_actions(continuous)
        return SAC("MlpPolicy", train_env, buffer_size=max(cfg.steps, 1), learning_starts=cfg.learning_starts,
                   batch_size=cfg.batch_size, train_freq=1, gradient_steps=sac_gradient_steps(cfg),
                   n_steps=cfg.td_steps, **common)  # fmt: skip
    # a budget below one rollout gets one shorter rollout (SB3 would run a whole n_steps x n_envs one)
    n_steps = max(2, min(cfg.n_steps, math.ceil(cfg.steps / cfg.n_envs)))
    return PPO("MlpPolicy", train_env, n_steps=n_steps, batch_size=min(cfg.batch_size, n_steps * cfg.n_envs),
               n_epochs=cfg.n_epochs, ent_coef=cfg.ent_coef, **common)  # fmt: skip


def make_policy(cfg: ImitateConfig, obs_space: spaces.Box, action_space: spaces.Space[Any]) -> BasePolicy:
    """An untrained policy network of ``cfg``'s learner, to load saved weights into."""
    kwargs = policy_kwargs(cfg, int(obs_space.shape[0]), isinstance(action_space, spaces.Box))
    if cfg.algo == "sac":
        _check_sac_actions(isinstance(action_space, spaces.Box))
        assert isinstance(action_space, spaces.Box)  # for the type checker
        return SACPolicy(obs_space, action_space, lambda _: 0.0, **kwargs)
    return ActorCriticPolicy(obs_space, action_space, lambda _: 0.0, **kwargs)
