"""``tpil imitate``: PPO (Stable-Baselines3) from ONE demonstration with the embedding reward.

The demonstration is a test-split trajectory, never seen by the representation's training: its FPV frames
through F_theta (first-person imitation) or one of its TPV views through F_phi (third-person imitation; TCN
uses its single encoder for both).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import save_file
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecEnvWrapper
from tqdm import tqdm

from tpil import checkpoint as ckpt
from tpil.data.dataset import open_dataset
from tpil.errors import TpilError
from tpil.evaluate import embed_frames, load_run
from tpil.outputs import check_output_dir, prepare_output_dir
from tpil.rl.reward import EmbeddingReward, cosine


@dataclass(frozen=True)
class ImitateConfig:
    """:param run: trained representation run directory.
    :param demo: ``tpv`` (third-person imitation) or ``fpv`` (first-person imitation).
    :param steps: PPO environment steps (the paper: 1e5 on Panda).
    :param out: output directory (default ``<run>/imitate-<demo>``).
    :param demo_traj: test-split trajectory used as the demonstration (default: the first).
    :param demo_view: TPV view of the demonstration (``tpv``).
    :param xi_r: reward threshold; default: calibrated, see :func:`calibrate_xi`.
    :param xi_quantile: the calibration's quantile (0.2: an expert run is rewarded on ~80% of its steps).
    :param reward: ``learned`` (the paper's) or ``env`` (the env's dense reward on the same observation:
        the ceiling that tells a poor learned reward from a task PPO cannot learn here).
    :param n_envs: parallel environments. :param vec: ``subproc`` or ``dummy``.
    :param eval_every: env steps between evaluations of true success (keeps the best model).
    :param eval_episodes: episodes per such evaluation. :param final_episodes: episodes of the final one.
    :param seed: PPO, env and evaluation seed. :param threads: torch threads in the main process.
    :param episode_length: PPO episode length (default: the env's own, or the demonstration's if longer;
        past the demonstration's end the reward compares with its last frame).
    :param auto_grasp: Panda only: the gripper closes by itself within 2 cm of the object (see
        ``PandaPickEnv``); the task-design lever that makes 1e5 PPO steps enough.
    """

    run: str
    demo: str = "tpv"
    steps: int = 100_000
    out: str | None = None
    demo_traj: str | None = None
    demo_view: int = 0
    xi_r: float | None = None
    xi_quantile: float = 0.2
    reward: str = "learned"
    n_envs: int = 8
    vec: str = "subproc"
    eval_every: int = 10_000
    eval_episodes: int = 20
    final_episodes: int = 100
    seed: int = 0
    threads: int = 1
    n_steps: int = 128
    batch_size: int = 256
    learning_rate: float = 3e-4
    gamma: float = 0.95
    ent_coef: float = 0.0
    auto_grasp: bool = True
    episode_length: int | None = None


def episode_length(env_id: str, demo_length: int, requested: int | None = None) -> int:
    """PPO episodes last the env's default episode, or the demonstration if it is longer. A demonstration
    may end at the expert's success (block world), long before the agent, starting elsewhere, can."""
    from tpil.envs import default_max_steps

    if requested is not None:
        if requested < 1:
            raise TpilError(f"--episode-length must be at least 1, got {requested}")
        return int(requested)
    return max(int(demo_length), default_max_steps(env_id))


def _env_fn(env_id: str, size: int, max_steps: int, seed: int, kwargs: dict[str, Any]) -> Any:
    def make() -> Any:
        import gymnasium as gym

        import tpil  # noqa: F401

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
    if shape is None or tuple(shape[:2]) != (size, size):
        venv.close()
        raise TpilError(f"{env_id}: FPV images are {shape} but the encoder takes {size}x{size}")
    return venv


class Encoders:
    """The frozen encoders of a run, batched, eval mode, no_grad."""

    def __init__(self, run: str) -> None:
        self.model, self.config = load_run(run)
        self.size = int(self.config["model"]["image_size"])
        self.h_dim = int(self.config["model"]["h_dim"])

    def fpv(self, frames: np.ndarray) -> np.ndarray:
        return embed_frames(self.model, frames, "fpv").astype(np.float32)

    def tpv(self, frames: np.ndarray) -> np.ndarray:
        return embed_frames(self.model, frames, "tpv").astype(np.float32)


def load_demo(enc: Encoders, cfg: ImitateConfig) -> dict[str, Any]:
    """The demonstration's state codes and the held-out expert runs used to calibrate xi_r."""
    data = enc.config["data"]["path"]
    with open_dataset(data) as ds:
        test = ds.split_names("test")
        if not test:
            raise TpilError(f"{data}: has no test split to take a demonstration from")
        name = cfg.demo_traj or test[0]
        traj = ds[name]
        if name not in test:
            raise TpilError(
                f"--demo-traj: {name} is in the train split of {data}; pick one of {', '.join(test)}"
            )
        if cfg.demo == "tpv":
            if not 0 <= cfg.demo_view < traj.num_views:
                raise TpilError(f"--demo-view must be in [0, {traj.num_views - 1}], got {cfg.demo_view}")
            demo_h = enc.tpv(np.asarray(traj.tpv[cfg.demo_view]))
        else:
            demo_h = enc.fpv(np.asarray(traj.fpv))
        others = [np.asarray(ds[n].fpv) for n in test if n != name] or [np.asarray(traj.fpv)]
        env_id = ds.env_id
    return {"name": name, "h": demo_h, "held_out_fpv": others, "env_id": env_id}


def calibrate_xi(enc: Encoders, demo_h: np.ndarray, held_out_fpv: list[np.ndarray], quantile: float) -> float:
    """``xi_r`` = the ``quantile`` of cos(h^F_t of a held-out expert run, h^E_t) over runs and timesteps:
    the same procedure for every model, so each gets the threshold at which an expert scores alike."""
    cos = []
    for frames in held_out_fpv:
        h = enc.fpv(frames)
        t = np.minimum(np.arange(len(h)), len(demo_h) - 1)
        cos.append(cosine(h, demo_h[t]))
    return float(np.quantile(np.concatenate(cos), quantile))


def run_episodes(venv: VecEnv, episodes: int, policy: Any | None, seed: int) -> dict[str, Any]:
    """Roll out ``episodes`` episodes; success if the object was lifted at any step; the continuous
    reward of the final step (it is a running best). ``policy=None`` acts uniformly at random."""
    venv.seed(seed)
    venv.action_space.seed(seed)
    obs = venv.reset()
    n = venv.num_envs
    succ_now = np.zeros(n, dtype=bool)
    learned_sum = np.zeros(n)
    successes: list[bool] = []
    cont: list[float] = []
    learned: list[float] = []
    while len(successes) < episodes:
        if policy is None:
            actions = np.stack([venv.action_space.sample() for _ in range(n)])
        else:
            actions, _ = policy.predict(obs, deterministic=True)
        obs, rewards, dones, infos = venv.step(actions)
        learned_sum += rewards
        for i, info in enumerate(infos):
            succ_now[i] |= bool(info.get("is_success", False))
            if dones[i]:
                successes.append(bool(succ_now[i]))
                cont.append(float(info.get("continuous_reward", 0.0)))
                learned.append(float(learned_sum[i]))
                succ_now[i] = False
                learned_sum[i] = 0.0
    s, c = np.asarray(successes[:episodes]), np.asarray(cont[:episodes])
    return {
        "episodes": episodes,
        "success_rate": float(s.mean()),
        "continuous_reward_mean": float(c.mean()),
        "continuous_reward_std": float(c.std()),
        "learned_return_mean": float(np.mean(learned[:episodes])),
    }


class ImitationCallback(BaseCallback):
    """Logs learned return and true success of finished episodes; evaluates and keeps the best model."""

    def __init__(self, eval_env: VecEnv, cfg: ImitateConfig, out: Path, bar: tqdm) -> None:
        super().__init__()
        self.eval_env, self.cfg, self.out, self.bar = eval_env, cfg, out, bar
        self.best: tuple[float, float] = (-1.0, -1.0)
        self.best_step = 0
        self.next_eval = cfg.eval_every
        self.history: list[dict[str, Any]] = []
        self._ret: np.ndarray | None = None
        self._succ: np.ndarray | None = None

    def _on_step(self) -> bool:
        infos, dones, rewards = self.locals["infos"], self.locals["dones"], self.locals["rewards"]
        if self._ret is None:
            self._ret = np.zeros(len(infos))
            self._succ = np.zeros(len(infos), dtype=bool)
        assert self._succ is not None
        self._ret += rewards
        for i, info in enumerate(infos):
            self._succ[i] |= bool(info.get("is_success", False))
            if dones[i]:
                self.logger.record_mean("imitate/learned_return", float(self._ret[i]))
                self.logger.record_mean("imitate/true_success", float(self._succ[i]))
                self.logger.record_mean(
                    "imitate/continuous_reward", float(info.get("continuous_reward", 0.0))
                )
                self._ret[i], self._succ[i] = 0.0, False
        self.bar.update(len(infos))
        if self.num_timesteps >= self.next_eval:
            self.next_eval += self.cfg.eval_every
            self.evaluate()
        return True

    def evaluate(self) -> None:
        r = run_episodes(self.eval_env, self.cfg.eval_episodes, self.model, self.cfg.seed + 10_000)
        self.logger.record("eval/success_rate", r["success_rate"])
        self.logger.record("eval/continuous_reward", r["continuous_reward_mean"])
        self.history.append({"step": self.num_timesteps, **r})
        key = (r["success_rate"], r["continuous_reward_mean"])
        if key > self.best:
            self.best, self.best_step = key, self.num_timesteps
            self.model.save(self.out / "best_model.zip")
        self.bar.set_postfix(succ=f"{r['success_rate']:.2f}", best=f"{self.best[0]:.2f}")


def validate(cfg: ImitateConfig) -> None:
    """Every field's range, checked before anything is read or written."""
    for name in ("steps", "n_envs", "eval_every", "eval_episodes", "final_episodes", "n_steps", "batch_size"):
        if getattr(cfg, name) < 1:
            raise TpilError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(cfg, name)}")
    for name in ("seed", "threads", "demo_view"):
        if getattr(cfg, name) < 0:
            raise TpilError(f"--{name.replace('_', '-')} must be 0 or more, got {getattr(cfg, name)}")
    if not 0.0 <= cfg.xi_quantile <= 1.0:
        raise TpilError(f"--xi-quantile must be in [0, 1], got {cfg.xi_quantile}")
    if cfg.xi_r is not None and not (math.isfinite(cfg.xi_r) and -1.0 <= cfg.xi_r <= 1.0):
        raise TpilError(f"--xi-r must be a cosine in [-1, 1], got {cfg.xi_r}")
    if cfg.vec not in ("subproc", "dummy"):
        raise TpilError(f"--vec must be subproc or dummy, got {cfg.vec!r}")
    for name in ("learning_rate", "gamma"):
        if not (
            math.isfinite(getattr(cfg, name)) and 0 < getattr(cfg, name) <= (1 if name == "gamma" else 10)
        ):
            raise TpilError(f"--{name.replace('_', '-')} is out of range: {getattr(cfg, name)}")
    if cfg.episode_length is not None and cfg.episode_length < 1:
        raise TpilError(f"--episode-length must be at least 1, got {cfg.episode_length}")


def imitate(cfg: ImitateConfig, overwrite: bool = False, progress: bool = True) -> dict[str, Any]:
    if cfg.demo not in ("tpv", "fpv"):
        raise TpilError(f"--demo must be tpv or fpv, got {cfg.demo!r}")
    if cfg.reward not in ("learned", "env"):
        raise TpilError(f"--reward must be learned or env, got {cfg.reward!r}")
    validate(cfg)
    enc = Encoders(cfg.run)
    if enc.config["train"]["model"] == "tcn-single" and cfg.demo == "tpv":
        raise TpilError(f"{cfg.run}: a single-view TCN never saw TPV frames; use --demo fpv")
    demo = load_demo(enc, cfg)
    out_arg = cfg.out or Path(cfg.run) / f"imitate-{cfg.demo}"
    inputs = [cfg.run, enc.config["data"]["path"]]
    check_output_dir(out_arg, "imitate", inputs, overwrite)
    torch.set_num_threads(cfg.threads)
    xi_r = (
        cfg.xi_r
        if cfg.xi_r is not None
        else calibrate_xi(enc, demo["h"], demo["held_out_fpv"], cfg.xi_quantile)
    )
    T = episode_length(demo["env_id"], len(demo["h"]), cfg.episode_length)
    out = prepare_output_dir(out_arg, "imitate", inputs, overwrite)
    reward_cfg = {
        "run": str(cfg.run),
        "demo": cfg.demo,
        "demo_traj": demo["name"],
        "demo_view": cfg.demo_view if cfg.demo == "tpv" else None,
        "xi_r": xi_r,
        "xi_quantile": cfg.xi_quantile if cfg.xi_r is None else None,
        "reward": cfg.reward,
        "episode_length": T,
        "demo_length": len(demo["h"]),
        "env_id": demo["env_id"],
    }
    ckpt.write_json(out / "reward_config.json", reward_cfg)

    def wrap(venv: VecEnv) -> VecEnv:
        wrapped = EmbeddingReward(venv, enc.fpv, demo["h"], xi_r)
        return _EnvRewardSwap(wrapped) if cfg.reward == "env" else wrapped

    kw = env_kwargs(demo["env_id"], cfg.auto_grasp)
    train_env = wrap(make_vec_env(demo["env_id"], enc.size, T, cfg.n_envs, cfg.seed, cfg.vec, kw))
    eval_env = wrap(
        make_vec_env(demo["env_id"], enc.size, T, min(cfg.n_envs, 4), cfg.seed + 5000, "dummy", kw)
    )
    policy_kwargs = {"net_arch": {"pi": [enc.h_dim, enc.h_dim], "vf": [enc.h_dim, enc.h_dim]}}
    model = PPO(
        "MlpPolicy",
        train_env,
        n_steps=cfg.n_steps,
        batch_size=cfg.batch_size,
        learning_rate=cfg.learning_rate,
        gamma=cfg.gamma,
        ent_coef=cfg.ent_coef,
        policy_kwargs=policy_kwargs,
        tensorboard_log=str(out / "tb"),
        seed=cfg.seed,
        device="cpu",
        verbose=0,
    )
    bar = tqdm(total=cfg.steps, desc=f"imitate {cfg.demo}", unit="step", disable=not progress)
    cb = ImitationCallback(eval_env, cfg, out, bar)
    t0 = time.perf_counter()
    try:
        model.learn(total_timesteps=cfg.steps, callback=cb, tb_log_name="ppo")
        train_seconds = time.perf_counter() - t0
        cb.evaluate()
    finally:
        bar.close()
        train_env.close()
    best = PPO.load(out / "best_model.zip", device="cpu")
    final = run_episodes(eval_env, cfg.final_episodes, best, cfg.seed + 20_000)
    eval_env.close()
    save_file(
        {k: v.contiguous() for k, v in best.policy.state_dict().items()}, str(out / "policy.safetensors")
    )
    result = {
        **final,
        "best_step": cb.best_step,
        "steps": cfg.steps,
        "train_seconds": train_seconds,
        "env_steps_per_s": cfg.steps / train_seconds,
        "xi_r": xi_r,
        "demo_traj": demo["name"],
        "config": asdict(cfg),
        "history": cb.history,
    }
    ckpt.write_json(out / "imitate.json", result)
    return result


def env_kwargs(env_id: str, auto_grasp: bool) -> dict[str, Any]:
    return {"auto_grasp": auto_grasp} if env_id == "tpil/PandaPick-v0" else {}


def evaluate_random(
    env_id: str, size: int, max_steps: int, episodes: int, seed: int, auto_grasp: bool = True
) -> dict[str, Any]:
    """The random-policy row: uniform actions, same episodes, env settings and success definition."""
    venv = make_vec_env(env_id, size, max_steps, 4, seed, "dummy", env_kwargs(env_id, auto_grasp))
    try:
        return run_episodes(venv, episodes, None, seed)
    finally:
        venv.close()


class _EnvRewardSwap(VecEnvWrapper):
    """The ceiling: keep the state-code observation, train on the env's own dense reward."""

    def reset(self) -> np.ndarray:
        return np.asarray(self.venv.reset())

    def step_wait(self) -> Any:
        obs, _, dones, infos = self.venv.step_wait()
        rewards = np.asarray([info["env_reward"] for info in infos], dtype=np.float32)
        return obs, rewards, dones, infos


def format_result(name: str, r: dict[str, Any]) -> str:
    return (
        f"{name:<34} success {r['success_rate']:.2f}   continuous reward "
        f"{r['continuous_reward_mean']:.1f} +- {r['continuous_reward_std']:.1f}   ({r['episodes']} episodes)"
    )
