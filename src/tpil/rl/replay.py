"""Replay a finished imitation run: its best policy for one episode on the env, with the reward it was
trained on and the cosine to the demonstration at every step (for figures; no dataset needed)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from safetensors.numpy import load_file
from stable_baselines3.common.vec_env import VecFrameStack

from tpil.errors import TpilError
from tpil.rl.demo import Encoders
from tpil.rl.envs import env_kwargs, make_vec_env
from tpil.rl.policy import load_imitation, recorded_config
from tpil.rl.wrapper import EmbeddingReward


def replay_episode(out: str | Path, seed: int = 30_000) -> dict[str, Any]:
    """One episode of the run's best policy (acting as its evaluation did): per step the learned reward,
    the cosine to the demonstration's frame of that step, the env's reward and success."""
    pol = load_imitation(out)
    rc = pol.reward_config
    cfg = recorded_config(out)
    if cfg.obs == "state":
        raise TpilError(f"{out}: trained on the privileged state: there is no learned reward to replay")

    demo_h = load_file(str(Path(out) / "demo.safetensors"))["demo_h"]
    enc = Encoders(rc["run"], "cpu")
    kw = env_kwargs(rc["env_id"], cfg)
    T = int(rc["episode_length"])
    base = make_vec_env(rc["env_id"], enc.size, T, 1, seed, "dummy", kw)
    venv: Any = EmbeddingReward(base, enc.fpv, pol.reward, demo_h, proprio=cfg.obs == "h+proprio")
    if (stack := cfg.frame_stack or 1) > 1:  # as the policy saw its observations in training
        venv = VecFrameStack(venv, n_stack=stack)
    try:
        obs: Any = venv.reset()
        steps: dict[str, list[float]] = {"learned": [], "cosine": [], "env": []}
        success = False
        for _ in range(T):
            obs, _, dones, infos = venv.step(pol.act(obs))
            steps["learned"].append(infos[0]["learned_reward"])
            steps["cosine"].append(infos[0]["cosine"])
            steps["env"].append(infos[0]["env_reward"])
            success |= bool(infos[0].get("is_success", False))
            if dones[0]:
                break
    finally:
        venv.close()
    return {**steps, "success": success, "reward": rc["reward"], "xi_r": rc["xi_r"], "seed": seed}
