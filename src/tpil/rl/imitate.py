"""``tpil imitate``: PPO (Stable-Baselines3) from ONE demonstration with the embedding reward.

The demonstration is a test-split trajectory, never seen by the representation's training: its FPV frames
through F_theta (first-person imitation) or one of its TPV views through F_phi (third-person imitation; TCN
uses its single encoder for both).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from safetensors.torch import save_file
from stable_baselines3 import PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import (
    DummyVecEnv,
    SubprocVecEnv,
    VecEnv,
    VecNormalize,
    sync_envs_normalization,
)
from tqdm import tqdm

from tpil import checkpoint as ckpt
from tpil.data.dataset import open_dataset
from tpil.errors import TpilError
from tpil.evaluate import embed_frames, run_dataset
from tpil.models import load, resolve_device
from tpil.outputs import check_output_dir, staged_output_dir
from tpil.rl.config import THRESHOLDED, ImitateConfig, env_gamma
from tpil.rl.reward import DemoReward, EmbeddingReward, cosine


def episode_length(env_id: str, requested: int | None = None) -> int:
    """PPO episodes last the env's own episode (its ``max_steps``), whatever the demonstration's length."""
    from tpil.envs import default_max_steps

    if requested is not None:
        if requested < 1:
            raise TpilError(f"--episode-length must be at least 1, got {requested}")
        return int(requested)
    return default_max_steps(env_id)


def _env_fn(env_id: str, size: int, max_steps: int, seed: int, kwargs: dict[str, Any]) -> Any:
    def make() -> Any:
        import multiprocessing
        import signal

        import gymnasium as gym

        if multiprocessing.parent_process() is not None:  # a SubprocVecEnv worker: the parent handles Ctrl-C
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        import tpil.envs  # noqa: F401  (registers the ids in a spawned worker)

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


class Encoders:
    """The frozen encoders of a run, batched, eval mode, no_grad, in the channels-last memory format
    (oneDNN's: an 8-frame batch took 4.8 ms against 7.6 ms on the AVX-512 machine; codes agree to 1e-5)."""

    def __init__(self, run: str, device: str = "cpu") -> None:
        self.run = run
        model, self.config = load(run, resolve_device(device))
        self.model = model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        self.size = int(self.config["model"]["image_size"])
        self.h_dim = int(self.config["model"]["h_dim"])

    def fpv(self, frames: np.ndarray) -> np.ndarray:
        return embed_frames(self.model, frames, "fpv", channels_last=True).astype(np.float32)

    def tpv(self, frames: np.ndarray) -> np.ndarray:
        return embed_frames(self.model, frames, "tpv", channels_last=True).astype(np.float32)


def load_demo(
    enc: Encoders, demo: str, demo_traj: str | None, demo_view: int, data: str | None = None
) -> dict[str, Any]:
    """The demonstration's state codes and the held-out expert runs used to calibrate xi_r, from the run's
    dataset (or ``data``, which must come from the same env)."""
    run_env = enc.config["data"].get("env_id")
    data = data or run_dataset(enc.run, enc.config)
    with open_dataset(data) as ds:
        if ds.env_id == "import":
            raise TpilError(
                f"{data}: was imported from recordings and has no environment to act in; imitation and "
                "reward-check need one (train, evaluate and figures work on imported data)"
            )
        if run_env is not None and ds.env_id != run_env:
            raise TpilError(f"--data: {data} comes from {ds.env_id}, the run was trained on {run_env}")
        test = ds.split_names("test")
        if not test:
            raise TpilError(f"{data}: has no test split to take a demonstration from")
        name = demo_traj or test[0]
        traj = ds[name]
        if name not in test:
            raise TpilError(
                f"--demo-traj: {name} is in the train split of {data}; pick one of {', '.join(test)}"
            )
        if demo == "tpv":
            if not 0 <= demo_view < traj.num_views:
                raise TpilError(f"--demo-view must be in [0, {traj.num_views - 1}], got {demo_view}")
            frames = np.asarray(traj.tpv[demo_view])
            demo_h = enc.tpv(frames)
        else:
            frames = np.asarray(traj.fpv)
            demo_h = enc.fpv(frames)
        others = [np.asarray(ds[n].fpv) for n in test if n != name] or [np.asarray(traj.fpv)]
        env_id = ds.env_id
    return {"name": name, "h": demo_h, "frames": frames, "held_out_fpv": others, "env_id": env_id}


def calibrate_xi(enc: Encoders, demo_h: np.ndarray, held_out_fpv: list[np.ndarray], quantile: float) -> float:
    """``xi_r`` = the ``quantile`` of cos(h^F_t of a held-out expert run, h^E_t) over runs and timesteps:
    the same procedure for every model, so each gets the threshold at which an expert scores alike."""
    cos = []
    for frames in held_out_fpv:
        h = enc.fpv(frames)
        t = np.minimum(np.arange(len(h)), len(demo_h) - 1)
        cos.append(cosine(h, demo_h[t]))
    return float(np.quantile(np.concatenate(cos), quantile))


def greedy(action_space: spaces.Space[Any]) -> bool:
    """Whether evaluation takes the policy's most likely action: yes for continuous actions (the Gaussian's
    mean), no for discrete ones, which are sampled: an argmax over a few discrete moves can repeat one
    that is blocked forever (measured in the block world: the argmax policy 0.60, its own samples 0.91)."""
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


class _Snapshot:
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


class ImitationCallback(BaseCallback):
    """Logs the training reward's return and true success of finished episodes; evaluates true success
    every ``eval_every`` steps and keeps the best policy (with its normaliser statistics)."""

    def __init__(self, eval_env: VecEnv, cfg: ImitateConfig, bar: tqdm) -> None:
        super().__init__()
        self.eval_env, self.cfg, self.bar = eval_env, cfg, bar
        self.best: tuple[float, float] = (-1.0, -1.0)
        self.best_step = 0
        self.snapshot: _Snapshot | None = None
        self.next_eval = cfg.eval_every
        self.history: list[dict[str, Any]] = []
        self._ret: np.ndarray | None = None
        self._succ: np.ndarray | None = None

    def _on_step(self) -> bool:
        infos, dones = self.locals["infos"], self.locals["dones"]
        if self._ret is None:
            self._ret = np.zeros(len(infos))
            self._succ = np.zeros(len(infos), dtype=bool)
        assert self._succ is not None
        for i, info in enumerate(infos):
            self._ret[i] += float(info.get("learned_reward", info.get("env_reward", 0.0)))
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
            while self.next_eval <= self.num_timesteps:
                self.next_eval += self.cfg.eval_every
            self.evaluate()
        return True

    def evaluate(self) -> None:
        train_env = self.model.get_env()
        if isinstance(train_env, VecNormalize) and isinstance(self.eval_env, VecNormalize):
            sync_envs_normalization(train_env, self.eval_env)
        r = run_episodes(self.eval_env, self.cfg.eval_episodes, self.model, self.cfg.seed + 10_000)
        self.logger.record("eval/success_rate", r["success_rate"])
        self.logger.record("eval/continuous_reward", r["continuous_reward_mean"])
        self.history.append({"step": self.num_timesteps, **r})
        key = (r["success_rate"], r["continuous_reward_mean"])
        if key > self.best:
            self.best, self.best_step = key, self.num_timesteps
            assert train_env is not None
            self.snapshot = _Snapshot(self.model, train_env)
        self.bar.set_postfix(succ=f"{r['success_rate']:.2f}", best=f"{self.best[0]:.2f}")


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
            venv = VecNormalize(venv, training=training, norm_obs=True, norm_reward=training, gamma=gamma)
        return venv

    train_env = wrap(make_vec_env(env_id, enc.size, T, cfg.n_envs, cfg.seed, cfg.vec, kw), True)
    eval_env = wrap(
        make_vec_env(env_id, enc.size, T, min(cfg.n_envs, 4), cfg.seed + 5000, "dummy", kw), False
    )
    return train_env, eval_env


def policy_kwargs(cfg: ImitateConfig, obs_dim: int, continuous: bool) -> dict[str, Any]:
    width = cfg.policy_width or obs_dim
    kw: dict[str, Any] = {"net_arch": {"pi": [width, width], "vf": [width, width]}}
    if continuous:
        kw["log_std_init"] = cfg.log_std_init
    return kw


def _reward_of(
    cfg: ImitateConfig, enc: Encoders, demo: dict[str, Any]
) -> tuple[DemoReward | None, float | None]:
    """The reward of ``cfg`` for this demonstration, and its threshold xi_r (None for unthresholded ones)."""
    xi_r = None
    if cfg.reward in THRESHOLDED:
        xi_r = cfg.xi_r
        if xi_r is None:
            xi_r = calibrate_xi(enc, demo["h"], demo["held_out_fpv"], cfg.xi_quantile)
    reward = None if cfg.reward == "env" else DemoReward(cfg.reward, demo["h"], xi_r)
    return reward, xi_r


def _action_space_json(space: spaces.Space[Any]) -> dict[str, Any]:
    if isinstance(space, spaces.Box):
        return {"type": "box", "low": space.low.tolist(), "high": space.high.tolist()}
    assert isinstance(space, spaces.Discrete)
    return {"type": "discrete", "n": int(space.n)}


def _ppo(cfg: ImitateConfig, train_env: VecEnv, out: Path) -> PPO:
    obs_shape = train_env.observation_space.shape
    assert obs_shape is not None and cfg.gamma is not None  # imitate() resolved the env's discount
    continuous = isinstance(train_env.action_space, spaces.Box)
    # a budget below one rollout gets one shorter rollout (SB3 would run a whole n_steps x n_envs one)
    n_steps = max(2, min(cfg.n_steps, math.ceil(cfg.steps / cfg.n_envs)))
    return PPO(
        "MlpPolicy",
        train_env,
        n_steps=n_steps,
        batch_size=min(cfg.batch_size, n_steps * cfg.n_envs),
        n_epochs=cfg.n_epochs,
        learning_rate=cfg.learning_rate,
        gamma=cfg.gamma,
        ent_coef=cfg.ent_coef,
        policy_kwargs=policy_kwargs(cfg, int(obs_shape[0]), continuous),
        tensorboard_log=str(out / "tb"),
        seed=cfg.seed,
        device="cpu",
        verbose=0,
    )


def _encoders_and_demo(cfg: ImitateConfig) -> tuple[Encoders, dict[str, Any]]:
    """The run's frozen encoders and the demonstration's codes, with the checks that need them."""
    enc = Encoders(cfg.run, cfg.device)
    if enc.config["train"]["model"] == "tcn-single" and cfg.demo == "tpv":
        raise TpilError(f"{cfg.run}: a single-view TCN never saw TPV frames; use --demo fpv")
    demo = load_demo(enc, cfg.demo, cfg.demo_traj, cfg.demo_view)
    return enc, demo


def _reward_config(cfg: ImitateConfig, demo: dict[str, Any], xi_r: float | None, T: int, train_env: VecEnv
                   ) -> dict[str, Any]:  # fmt: skip
    """``reward_config.json``: everything needed to rebuild the reward and the policy without the data."""
    return {
        "run": str(Path(cfg.run).resolve()),
        "demo": cfg.demo,
        "demo_traj": demo["name"],
        "demo_view": cfg.demo_view if cfg.demo == "tpv" else None,
        "xi_r": xi_r,
        "xi_quantile": cfg.xi_quantile if cfg.reward in THRESHOLDED and cfg.xi_r is None else None,
        "reward": cfg.reward,
        "obs": cfg.obs,
        "episode_length": T,
        "demo_length": len(demo["h"]),
        "env_id": demo["env_id"],
        "policy": {
            "obs_dim": int(train_env.observation_space.shape[0]),  # type: ignore[index]
            "action_space": _action_space_json(train_env.action_space),
        },  # fmt: skip
    }


def imitate(cfg: ImitateConfig, overwrite: bool = False, progress: bool = True) -> dict[str, Any]:
    """PPO from one demonstration; writes the reward, the demonstration's codes, the best policy and
    ``imitate.json`` into the output directory (:func:`load_imitation` reads them back).

    The directory is built under a temporary sibling name and moved into place only when ``imitate.json``
    is written (:func:`tpil.outputs.staged_output_dir`): Ctrl-C, SIGTERM or an error leave no output
    directory, a kill -9's leftover is removed by the next run, and an unfinished directory of tpil's
    (no ``imitate.json``) is replaced without ``--overwrite``."""
    enc, demo = _encoders_and_demo(cfg)
    cfg = replace(cfg, gamma=env_gamma(demo["env_id"], cfg.gamma))  # the env's discount unless given
    out_arg = cfg.out or Path(cfg.run) / f"imitate-{cfg.demo}"
    inputs = [cfg.run, run_dataset(cfg.run, enc.config)]
    check_output_dir(out_arg, "imitate", inputs, overwrite, finished="imitate.json")
    torch.set_num_threads(cfg.threads)
    reward, xi_r = _reward_of(cfg, enc, demo)
    T = episode_length(demo["env_id"], cfg.episode_length)
    with staged_output_dir(out_arg, "imitate", inputs, overwrite, finished="imitate.json") as out:
        result = _train_policy(cfg, enc, demo, reward, xi_r, T, out, progress)
        ckpt.write_json(out / "imitate.json", result)
    return result


def _train_policy(cfg: ImitateConfig, enc: Encoders, demo: dict[str, Any], reward: DemoReward | None,
                  xi_r: float | None, T: int, out: Path, progress: bool) -> dict[str, Any]:  # fmt: skip
    """PPO with the evaluation callback, then the best policy's final evaluation; writes the reward config,
    the demonstration and the policy into ``out``; returns ``imitate.json``'s content."""
    train_env, eval_env = build_envs(cfg, enc, demo, reward, T)
    ckpt.write_json(out / "reward_config.json", _reward_config(cfg, demo, xi_r, T, train_env))
    demo_tensors = {"demo_h": torch.as_tensor(demo["h"]), "demo_frames": torch.as_tensor(demo["frames"])}
    save_file(demo_tensors, str(out / "demo.safetensors"))  # the frames: figures need no dataset either
    model = _ppo(cfg, train_env, out)
    bar = tqdm(total=cfg.steps, desc=f"imitate {cfg.demo} {cfg.reward}", unit="step", disable=not progress)
    cb = ImitationCallback(eval_env, cfg, bar)
    t0 = time.perf_counter()
    try:
        model.learn(total_timesteps=cfg.steps, callback=cb, tb_log_name="ppo")
        train_seconds = time.perf_counter() - t0
        cb.evaluate()
        assert cb.snapshot is not None
        cb.snapshot.restore(model, eval_env)
        final = run_episodes(eval_env, cfg.final_episodes, model, cfg.seed + 20_000)
    finally:
        bar.close()
        model.logger.close()  # TensorBoard's files are complete before the directory moves
        train_env.close()
        eval_env.close()
    save_file(cb.snapshot.tensors(), str(out / "policy.safetensors"))
    return {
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


class ImitationPolicy:
    """A trained imitation run read back from its files alone (no dataset, nothing unpickled): the reward
    it was trained with and its best policy, acting on the same observations (``h``, ``h+proprio`` or
    ``state``) through the saved normaliser statistics."""

    def __init__(self, out: str | Path) -> None:
        from safetensors.torch import load_file
        from stable_baselines3.common.policies import ActorCriticPolicy

        out = Path(out)
        for name in ("reward_config.json", "demo.safetensors", "policy.safetensors", "imitate.json"):
            if not (out / name).exists():
                raise TpilError(f"{out}: not a finished imitation run (no {name}); run `tpil imitate` first")
        self.reward_config = ckpt.read_json(out / "reward_config.json")
        cfg = ImitateConfig(**ckpt.read_json(out / "imitate.json")["config"])
        demo_h = load_file(str(out / "demo.safetensors"))["demo_h"].numpy()
        kind = self.reward_config["reward"]
        self.reward = None if kind == "env" else DemoReward(kind, demo_h, self.reward_config["xi_r"])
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
        continuous = act["type"] == "box"
        self.policy = ActorCriticPolicy(obs_space, action_space, lambda _: 0.0,
                                        **policy_kwargs(cfg, int(pol["obs_dim"]), continuous))  # fmt: skip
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


def load_imitation(out: str | Path) -> ImitationPolicy:
    return ImitationPolicy(out)


def evaluate_random(env_id: str, size: int, max_steps: int, episodes: int, seed: int,
                    cfg: ImitateConfig | None = None) -> dict[str, Any]:  # fmt: skip
    """The random-policy row: uniform actions, same episodes, env settings and success definition."""
    venv = make_vec_env(env_id, size, max_steps, 4, seed, "dummy", env_kwargs(env_id, cfg))
    try:
        return run_episodes(venv, episodes, None, seed)
    finally:
        venv.close()


def format_result(name: str, r: dict[str, Any]) -> str:
    return (
        f"{name:<34} success {r['success_rate']:.2f}   continuous reward "
        f"{r['continuous_reward_mean']:.1f} +- {r['continuous_reward_std']:.1f}   ({r['episodes']} episodes)"
    )
