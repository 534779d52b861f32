"""The vectorised envs of imitation: one factory per worker, the settings every row shares, and the
rollouts that measure a policy's true success."""

from __future__ import annotations

import multiprocessing
import signal
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize

from tpil.envs import adapter_of, default_max_steps, register
from tpil.errors import TpilError
from tpil.rl.config import EPISODIC, ImitateConfig
from tpil.rl.demo import Encoders
from tpil.rl.reward import DemoReward, EmbeddingReward


def episode_length(env_id: str, requested: int | None = None) -> int:
    """PPO episodes last the env's own episode (its ``max_steps``), whatever the demonstration's length."""
    if requested is not None:
        if requested < 1:
            raise TpilError(f"--episode-length must be at least 1, got {requested}")
        return int(requested)
    return default_max_steps(env_id)


def _env_fn(env_id: str, size: int, max_steps: int, seed: int, kwargs: dict[str, Any]) -> Any:
    """A worker's env factory (an adapted env's adapter travels with it, registered in the worker)."""
    adapter = adapter_of(env_id)

    def make() -> Any:
        import tpil.envs  # noqa: F401  (registers the ids: cloudpickle sends this closure without its module)

        if multiprocessing.parent_process() is not None:  # a SubprocVecEnv worker: the parent handles Ctrl-C
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        if adapter is not None:
            register(adapter)
        env = gym.make(env_id, image_size=size, max_steps=max_steps, **kwargs)
        env.reset(seed=seed)
        return env

    return make


def make_vec_env(
    env_id: str, size: int, max_steps: int, n: int, seed: int, vec: str, kwargs: dict[str, Any] | None = None
) -> VecEnv:
    fns = [_env_fn(env_id, size, max_steps, seed + i, kwargs or {}) for i in range(n)]
    venv: VecEnv = (
        SubprocVecEnv(fns, start_method="spawn") if vec == "subproc" and n > 1 else DummyVecEnv(fns)
    )
    venv.seed(seed)
    shape = venv.observation_space.shape
    if (kwargs or {}).get("observation") == "state":
        return venv
    if shape is None or tuple(shape[:2]) != (size, size):
        venv.close()
        raise TpilError(f"{env_id}: FPV images are {shape} but the encoder takes {size}x{size}")
    return venv


def greedy(action_space: spaces.Space[Any]) -> bool:
    """Whether evaluation takes the policy's most likely action: yes for continuous actions (the Gaussian's
    mean), no for discrete ones, which are sampled: an argmax over a few discrete moves can repeat one
    that is blocked forever (docs/imitation.md, "Evaluation")."""
    return isinstance(action_space, spaces.Box)


def run_episodes(venv: VecEnv, episodes: int, policy: Any | None, seed: int) -> dict[str, Any]:
    """Roll out ``episodes`` episodes, a fixed share per env (so short, successful episodes are not
    over-counted); success if the task was solved at any step; the continuous reward of the final step (a
    running best). ``policy=None`` acts uniformly at random; a policy acts as :func:`greedy` says."""
    deterministic = greedy(venv.action_space)
    venv.seed(seed)
    venv.action_space.seed(seed)
    obs = venv.reset()
    n = venv.num_envs
    quota = np.full(n, episodes // n) + (np.arange(n) < episodes % n)
    done_count = np.zeros(n, dtype=np.int64)
    succ_now = np.zeros(n, dtype=bool)
    ret_sum = np.zeros(n)
    successes: list[bool] = []
    cont: list[float] = []
    returns: list[float] = []
    while (done_count < quota).any():
        if policy is None:
            actions = np.stack([venv.action_space.sample() for _ in range(n)])
        else:
            actions, _ = policy.predict(obs, deterministic=deterministic)
        obs, rewards, dones, infos = venv.step(actions)
        ret_sum += rewards
        for i, info in enumerate(infos):
            succ_now[i] |= bool(info.get("is_success", False))
            if dones[i]:
                if done_count[i] < quota[i]:
                    successes.append(bool(succ_now[i]))
                    cont.append(float(info.get("continuous_reward", 0.0)))
                    returns.append(float(ret_sum[i]))
                done_count[i] += 1
                succ_now[i] = False
                ret_sum[i] = 0.0
    s, c = np.asarray(successes), np.asarray(cont)
    return {
        "episodes": episodes,
        "success_rate": float(s.mean()),
        "continuous_reward_mean": float(c.mean()),
        "continuous_reward_std": float(c.std()),
        "return_mean": float(np.mean(returns)),
    }


def env_kwargs(env_id: str, cfg: ImitateConfig | None = None, observation: str = "fpv") -> dict[str, Any]:
    """The env settings of every imitation row (and of the random baseline): auto-grasp on Panda, the
    success-termination switch, and the privileged observation for ``--obs state``."""
    kw: dict[str, Any] = {}
    auto_grasp = True if cfg is None else cfg.auto_grasp
    if env_id == "tpil/PandaPick-v0":
        kw["auto_grasp"] = auto_grasp
    if observation == "state":
        kw["observation"] = "state"
    if cfg is not None and cfg.terminate_on_success:
        kw["terminate_on_success"] = True
    return kw


def build_envs(cfg: ImitateConfig, enc: Encoders, demo: dict[str, Any], reward: DemoReward | None, T: int,
               ) -> tuple[VecEnv, VecEnv]:  # fmt: skip
    """The training and evaluation vec envs: observation (``h``, ``h+proprio`` or ``state``), reward and
    normalisation wrappers, identical but for the evaluation's raw rewards and frozen statistics."""
    env_id = demo["env_id"]
    observation = "state" if cfg.obs == "state" else "fpv"
    kw = env_kwargs(env_id, cfg, observation)
    gamma = cfg.gamma
    assert gamma is not None, "imitate() resolves the env's discount before it builds the envs"

    def wrap(venv: VecEnv, training: bool) -> VecEnv:
        if cfg.obs != "state":
            absorbing = (gamma, T) if cfg.terminate_on_success else None
            venv = EmbeddingReward(
                venv, enc.fpv, reward, demo["h"], proprio=cfg.obs == "h+proprio", absorbing=absorbing
            )
        if cfg.normalize:
            # SAC's Q-targets need a reward whose scale does not drift: only PPO's is normalised
            # nor an episodic reward's, relabelled after the rollout in its own scale (tpil.rl.learn)
            norm_reward = training and cfg.algo == "ppo" and cfg.reward not in EPISODIC
            venv = VecNormalize(venv, training=training, norm_obs=True, norm_reward=norm_reward, gamma=gamma)
        return venv

    train_env = wrap(make_vec_env(env_id, enc.size, T, cfg.n_envs, cfg.seed, cfg.vec, kw), True)
    eval_env = wrap(
        make_vec_env(env_id, enc.size, T, min(cfg.n_envs, 4), cfg.seed + 5000, "dummy", kw), False
    )
    return train_env, eval_env


def evaluate_random(env_id: str, size: int, max_steps: int, episodes: int, seed: int,
                    cfg: ImitateConfig | None = None) -> dict[str, Any]:  # fmt: skip
    """The random-policy row: uniform actions, same episodes, env settings and success definition."""
    venv = make_vec_env(env_id, size, max_steps, 4, seed, "dummy", env_kwargs(env_id, cfg))
    try:
        return run_episodes(venv, episodes, None, seed)
    finally:
        venv.close()
