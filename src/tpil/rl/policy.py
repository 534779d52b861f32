"""The imitation policy as files: its weights and observation normaliser saved as safetensors, and read
back without the dataset (nothing pickled)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from safetensors.torch import load_file
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from tpil import checkpoint as ckpt
from tpil.errors import TpilError
from tpil.rl.algos import make_policy
from tpil.rl.config import ImitateConfig
from tpil.rl.envs import greedy
from tpil.rl.registry import EPISODIC, ORDERED_RULES, OT_PACE
from tpil.rl.rewards import build_reward


def action_space_json(space: spaces.Space[Any]) -> dict[str, Any]:
    if isinstance(space, spaces.Box):
        return {"type": "box", "low": space.low.tolist(), "high": space.high.tolist()}
    assert isinstance(space, spaces.Discrete)
    return {"type": "discrete", "n": int(space.n)}


class Snapshot:
    """The policy's weights and the observation normaliser's statistics at one moment (kept in memory,
    saved as safetensors: nothing is pickled or unpickled)."""

    def __init__(self, model: BaseAlgorithm, venv: VecEnv) -> None:
        self.policy = {k: v.detach().clone() for k, v in model.policy.state_dict().items()}
        rms = venv.obs_rms if isinstance(venv, VecNormalize) else None
        assert not isinstance(rms, dict)  # Box observations only
        self.obs_rms = None if rms is None else (rms.mean.copy(), rms.var.copy(), float(rms.count))

    def restore(self, model: BaseAlgorithm, eval_env: VecEnv) -> None:
        model.policy.load_state_dict(self.policy)
        if self.obs_rms is not None and isinstance(eval_env, VecNormalize):
            assert not isinstance(eval_env.obs_rms, dict)
            eval_env.obs_rms.mean, eval_env.obs_rms.var, eval_env.obs_rms.count = (
                self.obs_rms[0].copy(),
                self.obs_rms[1].copy(),
                self.obs_rms[2],
            )

    def tensors(self) -> dict[str, torch.Tensor]:
        t = {f"policy.{k}": v.contiguous() for k, v in self.policy.items()}
        if self.obs_rms is not None:
            t["obs_rms.mean"] = torch.as_tensor(self.obs_rms[0], dtype=torch.float64)
            t["obs_rms.var"] = torch.as_tensor(self.obs_rms[1], dtype=torch.float64)
            t["obs_rms.count"] = torch.tensor([self.obs_rms[2]], dtype=torch.float64)
        return t


def recorded_config(out: str | Path) -> ImitateConfig:
    """The config a finished run recorded in its ``imitate.json``. A run of the ordered reward recorded
    before its rules were settings (no ``advance``, no ``off_gate``) ran the first rules, not today's
    preset's; one of ot or temporal-ot recorded before its pace was a setting stretched the demonstration."""
    config = dict(ckpt.read_json(Path(out) / "imitate.json")["config"])
    if config.get("reward") == "ordered":
        for name, first in ORDERED_RULES.items():
            config.setdefault(name, first)
    if config.get("reward") in EPISODIC:
        config.setdefault("pace", OT_PACE)
    return ImitateConfig(**config)


class ImitationPolicy:
    """A trained imitation run read back from its files alone (no dataset, nothing unpickled): the reward
    it was trained with and its best policy, acting on the same observations (``h``, ``h+proprio`` or
    ``state``) through the saved normaliser statistics."""

    def __init__(self, out: str | Path) -> None:
        out = Path(out)
        for name in ("reward_config.json", "demo.safetensors", "policy.safetensors", "imitate.json"):
            if not (out / name).exists():
                raise TpilError(f"{out}: not a finished imitation run (no {name}); run `tpil imitate` first")
        self.reward_config = ckpt.read_json(out / "reward_config.json")
        cfg = recorded_config(out)
        demo_h = load_file(str(out / "demo.safetensors"))["demo_h"].numpy()
        gates = self.reward_config.get("frame_gates")
        gates = None if gates is None else np.asarray(gates)
        self.reward = build_reward(
            cfg, demo_h, self.reward_config["xi_r"], gates, self.reward_config["reward"]
        )
        tensors = load_file(str(out / "policy.safetensors"))
        pol = self.reward_config.get("policy")
        if pol is None:
            raise TpilError(f"{out / 'reward_config.json'}: made by an older tpil (no policy section); rerun")
        act = pol["action_space"]
        action_space: spaces.Space[Any] = (
            spaces.Box(np.asarray(act["low"], np.float32), np.asarray(act["high"], np.float32))
            if act["type"] == "box"
            else spaces.Discrete(int(act["n"]))
        )
        obs_space = spaces.Box(-np.inf, np.inf, (int(pol["obs_dim"]),), dtype=np.float32)
        self.policy = make_policy(cfg, obs_space, action_space)
        self.policy.load_state_dict({k[7:]: v for k, v in tensors.items() if k.startswith("policy.")})
        self.policy.set_training_mode(False)
        self.obs_mean = tensors["obs_rms.mean"].numpy() if "obs_rms.mean" in tensors else None
        self.obs_var = tensors["obs_rms.var"].numpy() if "obs_rms.var" in tensors else None

    def normalise(self, obs: np.ndarray) -> np.ndarray:
        """The observation as the policy saw it in training (SB3 VecNormalize: clip 10, epsilon 1e-8)."""
        if self.obs_mean is None or self.obs_var is None:
            return np.asarray(obs, dtype=np.float32)
        z = (np.asarray(obs, dtype=np.float64) - self.obs_mean) / np.sqrt(self.obs_var + 1e-8)
        return np.clip(z, -10.0, 10.0).astype(np.float32)

    def act(self, obs: np.ndarray, deterministic: bool | None = None) -> np.ndarray:
        """Actions for a batch of raw observations (B, obs_dim); by default as the evaluation acts
        (:func:`greedy`)."""
        if deterministic is None:
            deterministic = greedy(self.policy.action_space)
        actions, _ = self.policy.predict(self.normalise(obs), deterministic=deterministic)
        return np.asarray(actions)


def step_observation(cfg: ImitateConfig, fpv: Any, obs: Any, info: dict[str, Any]) -> np.ndarray:
    """One env's observation (1, D) as a run's policy sees it before any frame stack (what
    :class:`~tpil.rl.wrapper.EmbeddingReward` gives it in training, without an observed reward's fraction):
    the env's own observation on ``state``; else ``fpv`` (the run's FPV encoder) of the frame, then the
    proprioception on ``h+proprio``."""
    if cfg.obs == "state":
        return np.asarray(obs, np.float32)[None]
    parts = [fpv(np.asarray(obs)[None])]
    if cfg.obs == "h+proprio":
        parts.append(np.asarray(info["proprio"], np.float32)[None])
    return np.concatenate(parts, axis=1)


def stack_observation(last: np.ndarray | None, new: np.ndarray, k: int) -> np.ndarray:
    """What a ``--frame-stack K`` policy sees, one step at a time, as SB3's ``VecFrameStack`` gives it: the
    last ``k`` observations (B, D) side by side, oldest first, zeros before an episode's first (``last``
    None: ``new`` starts an episode)."""
    if last is None:
        last = np.zeros((new.shape[0], new.shape[1] * k), np.float32)
    return np.concatenate([last[:, new.shape[1] :], new], axis=1).astype(np.float32)


def load_imitation(out: str | Path) -> ImitationPolicy:
    return ImitationPolicy(out)
