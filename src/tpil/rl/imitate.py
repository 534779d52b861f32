"""``tpil imitate``: PPO (Stable-Baselines3) from ONE demonstration with the embedding reward.

The demonstration is a test-split trajectory, never seen by the representation's training: its FPV frames
through F_theta (first-person imitation) or one of its TPV views through F_phi (third-person imitation; TCN
uses its single encoder for both). Before PPO a short reward check scores expert, noisy and random rollouts
with the reward and says whether it orders them.
"""

from __future__ import annotations

from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import save_file
from stable_baselines3.common.vec_env import VecEnv

from tpil import checkpoint as ckpt
from tpil.errors import TpilError
from tpil.evaluate import run_dataset
from tpil.outputs import Claim, check_output_dir, staged_output_dir
from tpil.rl.check_config import RewardCheckConfig
from tpil.rl.config import ImitateConfig, env_gamma, env_obs
from tpil.rl.demo import Encoders, load_demo, reward_of, run_env_id
from tpil.rl.envs import build_envs, check_env_options, episode_length
from tpil.rl.learn import train_policy
from tpil.rl.policy import action_space_json, load_imitation
from tpil.rl.presets import env_action_repeat, env_frame_stack, env_log_std_init
from tpil.rl.registry import LEARNED_REWARDS, THRESHOLDED, reward_settings
from tpil.rl.reward_check import reward_check, verdict
from tpil.rl.rewards import Reward
from tpil.rl.stops import (
    Stops,
    gate_attempts,
    loose_gate_warning,
    reward_exploit,
    selected_step,
    stopped_line,
)

__all__ = ["format_result", "imitate", "load_imitation"]


def _encoders_and_demo(cfg: ImitateConfig) -> tuple[ImitateConfig, Encoders, dict[str, Any]]:
    """The run's frozen encoders and the demonstration's codes, read at the env's action repeat (resolved
    into the returned config), with the checks that need them."""
    enc = Encoders(cfg.run, cfg.device)
    if enc.config["train"]["model"] == "tcn-single" and cfg.demo == "tpv":
        raise TpilError(f"{cfg.run}: a single-view TCN never saw TPV frames; use --demo fpv")
    repeat = env_action_repeat(run_env_id(enc, cfg.data), cfg.action_repeat)
    cfg = replace(cfg, action_repeat=repeat)
    demo = load_demo(enc, cfg.demo, cfg.demo_traj, cfg.demo_view, cfg.data, repeat)
    return cfg, enc, demo


def _reward_config(cfg: ImitateConfig, demo: dict[str, Any], xi_r: float | None, T: int, train_env: VecEnv,
                   reward: Reward | None = None) -> dict[str, Any]:  # fmt: skip
    """``reward_config.json``: everything needed to rebuild the reward and the policy without the data."""
    return {
        "run": str(Path(cfg.run).resolve()),
        "demo": cfg.demo,
        "demo_traj": demo["name"],
        "demo_view": cfg.demo_view if cfg.demo == "tpv" else None,
        "demo_data": cfg.data,
        "xi_r": xi_r,
        "xi_quantile": cfg.xi_quantile if cfg.reward in THRESHOLDED and cfg.xi_r is None else None,
        "reward": cfg.reward,
        "window": cfg.window,
        "gate": cfg.gate,
        "advance": cfg.advance,
        "off_gate": cfg.off_gate,
        "tau": cfg.tau,
        "pace": cfg.pace,
        "frame_gates": None if (gates := getattr(reward, "frame_gates", None)) is None else gates.tolist(),
        "obs": cfg.obs,
        "episode_length": T,
        "action_repeat": cfg.action_repeat,
        "demo_length": len(demo["h"]),
        "env_id": demo["env_id"],
        "policy": {
            "obs_dim": int(train_env.observation_space.shape[0]),  # type: ignore[index]
            "action_space": action_space_json(train_env.action_space),
        },  # fmt: skip
    }


def check_reward(cfg: ImitateConfig, enc: Encoders, demo: dict[str, Any], xi_r: float | None
                 ) -> dict[str, Any] | None:  # fmt: skip
    """The reward check of ``cfg``'s reward and demonstration (``check_episodes`` per behaviour, on the
    reward check's own episode seeds), printed in one line; None for the env reward or 0 episodes."""
    if cfg.reward not in LEARNED_REWARDS or not cfg.check_episodes:
        return None
    spec: dict[str, Any] = reward_settings(cfg)
    spec |= {"xi_r": xi_r, "xi_quantile": gate_attempts(cfg.xi_quantile)[0]}  # the attempt's own gate
    rc = RewardCheckConfig(
        run=cfg.run, demo=cfg.demo, demo_traj=demo["name"], demo_view=cfg.demo_view, data=cfg.data,
        episodes=cfg.check_episodes, episode_length=cfg.episode_length,
        terminate_on_success=cfg.terminate_on_success, gamma=cfg.gamma, device=cfg.device,
        action_repeat=cfg.action_repeat, **spec,
    )  # fmt: skip
    s = reward_check(rc, enc, demo)
    ok, line = verdict(s, cfg.reward)
    print(line + ("" if xi_r is None else f"; gate xi_r {xi_r:.3f}"), flush=True)
    if warning := loose_gate_warning(cfg.reward, xi_r):
        print(warning, flush=True)
    r = s["rewards"][cfg.reward]
    return {"episodes": cfg.check_episodes, "ordered": ok, "auc_success": r["auc_success"],
            "gap_expert_30": r["gap_expert_30"], "expert_path_spearman": r["expert_path_spearman"],
            "spearman_env_return": r["spearman_env_return"], "exploitable": r.get("exploitable"),
            "exploited_by": r.get("exploited_by", []),
            "learned_return": {k: b["learned_return_mean"] for k, b in r["behaviours"].items()}
                              | ({"demonstration": r["demonstration_return"]}
                                 if "demonstration_return" in r else {})}  # fmt: skip


def imitate(
    cfg: ImitateConfig, overwrite: bool | None = None, progress: bool | None = None
) -> dict[str, Any]:
    """The reward check, then PPO from one demonstration; writes the reward, the demonstration's codes,
    the selected policy and ``imitate.json`` into the output directory (:func:`load_imitation` reads them
    back).

    The directory is built under a temporary sibling name and moved into place only when ``imitate.json``
    is written (:func:`tpil.outputs.staged_output_dir`): Ctrl-C, SIGTERM or an error leave no output
    directory, a kill -9's leftover is removed by the next run, and an unfinished directory of tpil's
    (no ``imitate.json``) is replaced without ``--overwrite``. ``overwrite`` and ``progress``: default
    ``cfg.overwrite`` and not ``cfg.quiet``."""
    overwrite = cfg.overwrite if overwrite is None else overwrite
    progress = not cfg.quiet if progress is None else progress
    cfg, enc, demo = _encoders_and_demo(cfg)
    env_id = demo["env_id"]  # the env's discount, observation and policy settings unless given
    check_env_options(env_id, cfg)
    obs = env_obs(env_id, cfg.obs)
    cfg = replace(cfg, gamma=env_gamma(env_id, cfg.gamma), obs=obs,
                  frame_stack=env_frame_stack(env_id, obs, cfg.frame_stack),
                  log_std_init=env_log_std_init(env_id, cfg.log_std_init))  # fmt: skip
    out_arg = cfg.out or Path(cfg.run) / f"imitate-{cfg.demo}"
    inputs = [cfg.run, cfg.data or run_dataset(cfg.run, enc.config)]  # the data the demonstration comes from
    check_output_dir(out_arg, "imitate", inputs, overwrite, finished="imitate.json")
    with Claim(out_arg):  # a second writer of the output is refused now, not after this one's PPO
        return _imitate(cfg, enc, demo, out_arg, inputs, overwrite, progress)


def _imitate(cfg: ImitateConfig, enc: Encoders, demo: dict[str, Any], out_arg: str | Path, inputs: list[Any],
             overwrite: bool, progress: bool) -> dict[str, Any]:  # fmt: skip
    torch.set_num_threads(cfg.threads)
    T = episode_length(demo["env_id"], cfg.episode_length)
    quantiles = gate_attempts(cfg.xi_quantile)
    attempts: list[dict[str, Any]] = []
    with staged_output_dir(out_arg, "imitate", inputs, overwrite, finished="imitate.json") as out:
        demo_tensors = {"demo_h": torch.as_tensor(demo["h"]), "demo_frames": torch.as_tensor(demo["frames"])}
        save_file(demo_tensors, str(out / "demo.safetensors"))  # the frames: figures need no dataset either
        for n, q in enumerate(quantiles):
            qcfg = replace(cfg, xi_quantile=q)
            reward, xi_r = reward_of(qcfg, enc, demo)
            check = check_reward(qcfg, enc, demo, xi_r)
            stops = Stops.of(qcfg, check, last_try=n == len(quantiles) - 1)
            train_env, eval_env = build_envs(qcfg, enc, demo, reward, T)
            ckpt.write_json(
                out / "reward_config.json", _reward_config(qcfg, demo, xi_r, T, train_env, reward)
            )
            result, policy = train_policy(qcfg, train_env, eval_env, out, progress, stops)
            attempts.append({"xi_quantile": q, "xi_r": xi_r, "stopped": result["stopped"]})
            if policy is not None:
                break
            s = result["stopped"]
            print(f"gate {q} (xi_r {xi_r:.3f}): the learned return {s['learned_return']:.1f} passed the "
                  f"exploit bound {s['bound']:.1f} at step {s['step']}; starting again with a stricter gate",
                  flush=True)  # fmt: skip
        assert policy is not None  # the last attempt always finishes
        if result["stopped"] is not None:
            print(stopped_line(result["stopped"], cfg.steps), flush=True)
        save_file(policy.tensors(), str(out / "policy.safetensors"))
        config = {k: v for k, v in asdict(cfg).items() if k not in ("overwrite", "quiet")}  # how it ran
        best_return = max(h["return_mean"] for h in result["history"])
        result |= {"xi_r": xi_r, "xi_quantile": q, "demo_traj": demo["name"], "reward_check": check,
                   "config": config, "reward_exploit": reward_exploit(check, best_return),
                   "gate_attempts": attempts,
                   "steps_all_attempts": sum(a["stopped"]["step"] if a["stopped"] else result["steps_run"]
                                             for a in attempts)}  # fmt: skip
        ckpt.write_json(out / "imitate.json", result)
    return result


def format_result(name: str, r: dict[str, Any]) -> str:
    return (
        f"{name:<34} success {r['success_rate']:.2f}   continuous reward "
        f"{r['continuous_reward_mean']:.1f} +- {r['continuous_reward_std']:.1f}   ({r['episodes']} episodes)"
    )


def run_imitate(cfg: ImitateConfig) -> None:
    """``tpil imitate``: the result of the selected policy, and every selection's success."""
    result = imitate(cfg)
    xi = f" (xi_r {result['xi_r']:.3f})" if result["xi_r"] is not None else ""
    label = f"{cfg.demo} demo, {result['config']['reward']} reward{xi}"
    print(format_result(label, result))
    others = ", ".join(f"{name} (step {r['step']}) {r['success_rate']:.2f}"
                       for name, r in result["selections"].items())  # fmt: skip
    print(f"kept the {cfg.select} policy, step {selected_step(result)}; every selection: {others}; "
          f"{result['env_steps_per_s']:.0f} env steps/s")  # fmt: skip
    ex = result.get("reward_exploit")
    if ex and ex["suspected"]:
        print(f"warning: PPO's learned return reached {ex['policy_return']:.1f}, past the exploit bound "
              f"{ex['bound']:.1f} (far above what the expert and the demonstration itself earn): it likely "
              "exploits the reward rather than doing the task; try --xi-quantile auto (a stricter gate each "
              "time), or another demonstration")  # fmt: skip
