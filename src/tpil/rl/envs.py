"""The vectorised envs of imitation: one factory per worker, the settings every row shares, and the
rollouts that measure a policy's true success."""

from __future__ import annotations

import multiprocessing
import os
import signal
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecFrameStack, VecNormalize

from tpil.envs import adapter_of, default_max_steps, register
from tpil.envs.adapter import repeat_problem
from tpil.errors import TpilError
from tpil.models import resolve_device
from tpil.rl.check_config import RewardCheckConfig
from tpil.rl.config import ImitateConfig
from tpil.rl.demo import Encoders, WorkerEncoder
from tpil.rl.grouped import GroupedVecEnv
from tpil.rl.registry import EPISODIC
from tpil.rl.rewards import Reward
from tpil.rl.wrapper import EmbeddingReward


def episode_length(env_id: str, requested: int | None = None) -> int:
    """PPO episodes last the env's own episode (its ``max_steps``), whatever the demonstration's length."""
    if requested is not None:
        if requested < 1:
            raise TpilError(f"--episode-length must be at least 1, got {requested}")
        return int(requested)
    return default_max_steps(env_id)


def check_env_options(env_id: str, cfg: ImitateConfig) -> None:
    """The env settings of ``cfg`` that ``env_id`` does not have, refused in one line before any work:
    Panda's auto-grasp switch elsewhere, and ``--action-repeat`` (:func:`check_action_repeat`)."""
    if not cfg.auto_grasp and env_id != "tpil/PandaPick-v0":
        raise TpilError(f"--no-auto-grasp switches off Panda's gripper closing by itself; {env_id} has no "
                        "auto-grasp: drop it")  # fmt: skip
    check_action_repeat(env_id, cfg)


def check_action_repeat(env_id: str, cfg: ImitateConfig | RewardCheckConfig) -> None:
    """``--action-repeat``, refused in one line before any work: on an env that steps one action a step
    (only adapted envs repeat), and past an outside env's own episode limit."""
    if cfg.action_repeat in (None, 1):
        return
    adapter = adapter_of(env_id)
    if adapter is None:
        raise TpilError(f"--action-repeat: {env_id} steps one action a step; adapted envs (Meta-World) "
                        "repeat actions")  # fmt: skip
    inner = adapter.make(**adapter.make_kwargs)
    try:
        problem = repeat_problem(inner, episode_length(env_id, cfg.episode_length), cfg.action_repeat)
    finally:
        inner.close()
    if problem:
        raise TpilError(f"--action-repeat {cfg.action_repeat}: {problem} (--episode-length)")


class EncodedFrames(gym.ObservationWrapper):
    """The frozen FPV encoder inside a ``SubprocVecEnv`` worker: the worker sends the frame's state code
    ``h`` (D floats) instead of the frame (``--vec subproc --encode workers``); the codes equal the main
    process's batched ones to float rounding (tested to 1e-5)."""

    def __init__(self, env: gym.Env, run: str) -> None:
        super().__init__(env)
        self.encode = WorkerEncoder(run)
        self.observation_space = self.encode.space

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return self.encode(np.asarray(observation)[None])[0]


def _env_fn(env_id: str, size: int, max_steps: int, seed: int, kwargs: dict[str, Any],
            encoder_run: str | None = None) -> Any:  # fmt: skip
    """A worker's env factory (an adapted env's adapter travels with it, registered in the worker);
    ``encoder_run``: wrap it in :class:`EncodedFrames` with that run's FPV encoder."""
    adapter = adapter_of(env_id)

    def make() -> Any:
        import tpil.envs  # noqa: F401  (registers the ids: cloudpickle sends this closure without its module)

        if multiprocessing.parent_process() is not None:  # a SubprocVecEnv worker: the parent handles Ctrl-C
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        if adapter is not None:
            register(adapter)
        env = gym.make(env_id, image_size=size, max_steps=max_steps, **kwargs)
        if (
            encoder_run is not None
        ):  # imported here: a worker that does not encode skips torch (15 s to import
            # tpil.rl.envs beside a PPO lane, 1.6 s for tpil.envs)
            from tpil.rl.envs import EncodedFrames

            env = EncodedFrames(env, encoder_run)
        env.reset(seed=seed)
        return env

    return make


# What every worker imports before it builds its env: the fork server imports them once, and each worker
# forked from it starts with them loaded. "__main__" matters most: a spawned worker runs the main module
# again (for ``tpil``, its script imports the whole CLI, torch and SB3 included), which made the 12 workers
# of a run take 30 s to start on 2 cores (measured); the server runs it once per process.
WORKER_PRELOAD = ["__main__", "stable_baselines3.common.vec_env.subproc_vec_env", "tpil.envs"]


def start_method() -> str:
    """``forkserver`` where the platform has it (workers forked from one clean server process that has the
    imports of :data:`WORKER_PRELOAD`; forking this process itself is unsafe once torch has threads),
    else ``spawn``."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return "spawn"
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(WORKER_PRELOAD)  # read when the server starts: once per process
    return "forkserver"


def make_vec_env(
    env_id: str,
    size: int,
    max_steps: int,
    n: int,
    seed: int,
    vec: str,
    kwargs: dict[str, Any] | None = None,
    encoder_run: str | None = None,
) -> VecEnv:
    """``n`` envs in ``SubprocVecEnv`` workers (``vec`` subproc), in one worker per core, several envs each
    (``grouped``, :class:`~tpil.rl.grouped.GroupedVecEnv`), or in this process (``dummy``); ``encoder_run``:
    the workers send that run's FPV codes instead of frames (one at a time with :class:`EncodedFrames`, or
    as one batch per grouped worker)."""
    per_env = encoder_run if vec == "subproc" else None  # grouped workers encode their envs in one batch
    fns = [_env_fn(env_id, size, max_steps, seed + i, kwargs or {}, per_env) for i in range(n)]
    venv: VecEnv
    if vec == "grouped" and n > 1:
        venv = GroupedVecEnv(fns, available_cores(), encoder_run, start_method())
    elif vec == "subproc" and n > 1:
        venv = SubprocVecEnv(fns, start_method=start_method())
    else:
        venv = DummyVecEnv(fns)
    venv.seed(seed)
    shape = venv.observation_space.shape
    if (kwargs or {}).get("observation") == "state" or encoder_run is not None:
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
    success-termination switch, the privileged observation for ``--obs state``, an adapted env's action
    repeat."""
    kw: dict[str, Any] = {}
    auto_grasp = True if cfg is None else cfg.auto_grasp
    if env_id == "tpil/PandaPick-v0":
        kw["auto_grasp"] = auto_grasp
    if observation == "state":
        kw["observation"] = "state"
    if cfg is not None and cfg.terminate_on_success:
        kw["terminate_on_success"] = True
    if cfg is not None and (cfg.action_repeat or 1) > 1:
        kw["action_repeat"] = cfg.action_repeat
    return kw


def encode_in_workers(cfg: ImitateConfig) -> bool:
    """``--encode``: whether the training env's workers encode their own frames. ``auto`` does so on the CPU
    for ``grouped`` workers (each encodes its envs' frames as one batch), and for ``subproc`` ones only
    with a core for every worker: one frame at a time costs a worker about 2x a frame of the main
    process's batch (measured), which pays only where the workers encode side by side while the main
    process would encode alone (BENCHMARKS.md, "A sweep in an hour"); a GPU encoder stays in the main
    process."""
    if cfg.obs == "state" or cfg.vec == "dummy" or cfg.n_envs < 2:
        return False
    if cfg.encode == "auto":
        cpu = resolve_device(cfg.device).type == "cpu"
        return cpu and (cfg.vec == "grouped" or available_cores() >= cfg.n_envs)
    return cfg.encode == "workers"


def available_cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def build_envs(cfg: ImitateConfig, enc: Encoders, demo: dict[str, Any], reward: Reward | None, T: int,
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
            encoder = None if training and in_workers else enc.fpv  # None: the workers sent codes
            venv = EmbeddingReward(
                venv, encoder, reward, demo["h"], proprio=cfg.obs == "h+proprio", absorbing=absorbing
            )
        # the last K observations side by side (terminal ones stacked too)
        if (stack := cfg.frame_stack or 1) > 1:
            venv = VecFrameStack(venv, n_stack=stack)
        if cfg.normalize:
            # SAC's Q-targets need a reward whose scale does not drift: only PPO's is normalised
            # nor an episodic reward's, relabelled after the rollout in its own scale (tpil.rl.learn)
            norm_reward = training and cfg.algo == "ppo" and cfg.reward not in EPISODIC
            venv = VecNormalize(venv, training=training, norm_obs=True, norm_reward=norm_reward, gamma=gamma)
        return venv

    in_workers = encode_in_workers(cfg)
    train_env = wrap(make_vec_env(env_id, enc.size, T, cfg.n_envs, cfg.seed, cfg.vec, kw,
                                  enc.run if in_workers else None), True)  # fmt: skip
    # the evaluations' episodes (every 10k steps, and 100 per selection at the end) run in workers too:
    # 4 envs stepped 279-298 env steps/s in workers against 182-231 in the main process (measured)
    eval_env = wrap(
        make_vec_env(env_id, enc.size, T, min(cfg.n_envs, 4), cfg.seed + 5000, cfg.vec, kw), False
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
