"""``tpil reward-check``: is a learned reward worth optimising? Measured without PPO.

On new object positions (or layouts) it rolls out four behaviours, ``episodes`` each: the oracle expert,
the expert with 30% and with 60% of its actions replaced by uniformly random ones, and a random policy.
Every episode is scored with each learned reward (:class:`~tpil.rl.rewards.Reward`) from the same
demonstration. A reward worth optimising orders expert > noisy > random, tells successful from failed
episodes (ROC AUC of the learned return) and agrees with the env's dense return (Spearman rank
correlation).
"""

from __future__ import annotations

from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from tpil import checkpoint as ckpt
from tpil.envs import make, make_expert, make_off_path
from tpil.outputs import Claim, check_output_dir, prepare_output_dir
from tpil.rl.check_config import RewardCheckConfig
from tpil.rl.config import env_gamma
from tpil.rl.demo import Encoders, calibrate_xi, frame_gates, load_demo, run_env_id
from tpil.rl.envs import check_action_repeat, env_kwargs, episode_length
from tpil.rl.presets import env_action_repeat
from tpil.rl.registry import THRESHOLDED
from tpil.rl.rewards import Reward, build_reward
from tpil.rl.stops import loose_gate_warning

BEHAVIOURS: tuple[tuple[str, float], ...] = (
    ("expert", 0.0),
    ("expert, 30% random actions", 0.3),
    ("expert, 60% random actions", 0.6),
    ("random", 1.0),
)


def rollout(env: Any, expert: Any, seed: int, p_random: float, rng: np.random.Generator, stride: int = 1
            ) -> dict[str, Any]:  # fmt: skip
    """One episode of ``env.max_steps`` env steps; each step the expert's action is replaced by a random
    one with probability ``p_random`` (the expert still sees every state, so it recovers where it can).
    ``stride`` K > 1: what an agent acting every K steps sees: the frames after every K-th step (and the
    last), and a random action drawn at those steps and held for K."""
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    expert.reset()
    frames, env_return, success, terminated = [obs], 0.0, bool(info["is_success"]), False
    rel = [_relative_target(env)]
    held = None
    for i in range(env.max_steps):
        action = expert.act()
        if i % stride == 0:
            held = env.action_space.sample() if rng.random() < p_random else None
        if held is not None:
            action = held
        obs, r, terminated, truncated, info = env.step(action)
        env_return += float(r)
        success = success or bool(info["is_success"])
        if (i + 1) % stride == 0 or terminated or truncated or i + 1 == env.max_steps:
            frames.append(obs)
            rel.append(_relative_target(env))
        if terminated or truncated:
            break
    return {
        "frames": np.stack(frames),
        "relative_target": np.stack(rel),
        "env_return": env_return,
        "success": success,
        "terminated": terminated,
    }


def _relative_target(env: Any) -> np.ndarray:
    """The task's target relative to the agent (Panda: object minus hand; block world: pillar minus
    player; an adapted env: its distance to the target), what a policy acting on ``h`` alone must read
    from it."""
    s = env.state()
    if hasattr(s, "observation"):  # an adapted env: the distance to its target
        return np.asarray([s.distance], dtype=np.float64)
    if hasattr(s, "object_position"):
        return np.asarray(s.object_position - s.ee_position, dtype=np.float64)
    return np.asarray(s.pillar_position - s.player_position, dtype=np.float64)


def linear_probe_r2(h: np.ndarray, y: np.ndarray, split: np.ndarray) -> float:
    """R^2 on held-out frames of a ridge regression from codes ``h`` to targets ``y`` (``split`` True:
    training frames): how much of the relative target position ``h`` carries, linearly."""
    from sklearn.linear_model import Ridge
    from sklearn.metrics import r2_score

    model = Ridge(alpha=1e-3).fit(h[split], y[split])
    return float(r2_score(y[~split], model.predict(h[~split])))


def roc_auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """ROC AUC of ``scores`` for binary ``labels``; NaN when only one class is present."""
    from sklearn.metrics import roc_auc_score

    if labels.min() == labels.max():
        return float("nan")
    return float(roc_auc_score(labels, scores))


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.stats import spearmanr

    if np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    return float(spearmanr(a, b).statistic)


def reward_check(cfg: RewardCheckConfig, enc: Encoders | None = None, demo: dict[str, Any] | None = None
                 ) -> dict[str, Any]:  # fmt: skip
    """Roll out every behaviour, score it with every requested reward; returns the summary (and the
    per-step rewards of the first expert and random episodes, for the plot). ``enc`` and ``demo``: the
    run's encoders and demonstration when the caller has them already (``tpil imitate``'s check)."""
    enc = enc or Encoders(cfg.run, cfg.device)
    repeat = env_action_repeat(run_env_id(enc, cfg.data), cfg.action_repeat)
    cfg = replace(cfg, action_repeat=repeat)
    demo = demo or load_demo(enc, cfg.demo, cfg.demo_traj, cfg.demo_view, cfg.data, repeat)
    env_id = demo["env_id"]
    check_action_repeat(env_id, cfg)
    T = episode_length(env_id, cfg.episode_length)  # the agent's steps; the env runs T x action_repeat
    cfg = replace(cfg, gamma=env_gamma(env_id, cfg.gamma))  # recorded in reward_check.json as used
    xi_r = cfg.xi_r
    if xi_r is None and set(THRESHOLDED) & set(cfg.kinds):
        xi_r = calibrate_xi(enc, demo["h"], demo["held_out_fpv"], cfg.xi_quantile)
    gates = frame_gates(cfg, enc, demo, reward="ordered")
    built = {k: build_reward(cfg, demo["h"], xi_r, gates, kind=k) for k in cfg.kinds}
    rewards = {k: r for k, r in built.items() if r is not None}  # the check's kinds are learned ones
    kw = env_kwargs(env_id) | ({"terminate_on_success": True} if cfg.terminate_on_success else {})
    env = make(env_id, image_size=enc.size, max_steps=T * repeat, **kw).unwrapped
    try:
        episodes, traces, probe = _score_behaviours(cfg, env, enc, rewards, T, len(demo["h"]))
    finally:
        env.close()
    summary = summarise(cfg, episodes, traces, xi_r, demo["name"], env_id)
    summary["probe_r2_relative_target"] = linear_probe_r2(*probe)
    if demo.get("fpv") is not None:  # what the demonstration itself earns, seen from the agent's camera
        h, gamma = enc.fpv(demo["fpv"]), env_gamma(env_id, cfg.gamma)
        for k, reward in rewards.items():
            summary["rewards"][k]["demonstration_return"] = demonstration_return(
                reward, h, demo.get("success_frame"), T, gamma, cfg.terminate_on_success
            )
    return summary


def demonstration_return(reward: Reward, h: np.ndarray, success_frame: int | None, horizon: int, gamma: float,
                         terminate_on_success: bool) -> float:  # fmt: skip
    """The learned return of the demonstration's own first-person frames (codes ``h`` (T + 1, D), reset
    frame first), scored as an episode of the agent would be: up to its first success (``success_frame``)
    and then, where success ends an episode, its absorbing tail until ``horizon``; its whole length
    (at most ``horizon`` steps) otherwise. What doing exactly this demonstration earns."""
    end = min(len(h) - 1, horizon)
    ends_early = terminate_on_success and success_frame is not None and 1 <= success_frame <= end
    if ends_early:
        assert success_frame is not None
        end = success_frame
    rewards, states = reward.state_path(h[: end + 1])
    total = float(rewards.sum())
    if ends_early:
        total += reward.absorbing(h[end], states[-1], float(rewards[-1]), end, horizon, gamma)
    return total


Scored = tuple[list[dict[str, Any]], dict[str, Any], tuple[np.ndarray, ...]]


def _score_behaviours(
    cfg: RewardCheckConfig, env: Any, enc: Encoders, rewards: dict[str, Reward], T: int, demo_length: int
) -> Scored:
    """Every behaviour's episodes scored by every reward: the episode records, the traces of the first
    expert and random episodes, and the (codes, relative target, fit split) of the linear probe. The
    env's off-path behaviours (:func:`tpil.envs.make_off_path`) follow the four of :data:`BEHAVIOURS`."""
    assert cfg.gamma is not None
    expert = make_expert(env)
    actors = [(name, p, expert) for name, p in BEHAVIOURS]
    k = cfg.action_repeat  # the demonstration's frames are every k-th of its env steps
    assert k is not None  # reward_check() resolved it
    actors += [(name, 0.0, actor) for name, actor in make_off_path(env, demo_length * k).items()]
    episodes: list[dict[str, Any]] = []
    traces: dict[str, dict[str, list[float]]] = {}
    probe: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    for b, (name, p, actor) in enumerate(actors):
        rng = np.random.default_rng(cfg.seed + 7919 * b)
        for i in range(cfg.episodes):
            ep = rollout(env, actor, cfg.seed + i, p, rng, k)
            h = enc.fpv(ep["frames"])
            if b < len(BEHAVIOURS):  # the probe reads the four behaviours its figures were measured on
                probe.append((h, ep["relative_target"], np.full(len(h), i % 2 == 0)))  # even episodes fit
            paths = {k: r.state_path(h) for k, r in rewards.items()}
            per_step = {k: v for k, (v, _) in paths.items()}
            bonus = {
                k: rewards[k].absorbing(h[-1], p[-1], float(v[-1]), len(v), T,
                                        cfg.gamma) if ep["terminated"] else 0.0
                for k, (v, p) in paths.items()
            }  # fmt: skip
            if i == 0 and name in ("expert", "random"):
                traces[name] = {k: v.tolist() for k, v in per_step.items()}
            episodes.append(
                {
                    "behaviour": name,
                    "seed": cfg.seed + i,
                    "success": ep["success"],
                    "env_return": ep["env_return"],
                    "learned_return": {k: float(v.sum()) + bonus[k] for k, v in per_step.items()},
                    "path_spearman": {k: spearman(v, np.arange(len(v))) for k, v in per_step.items()},
                    "steps": len(ep["frames"]) - 1,
                }
            )
    stacked = tuple(np.concatenate([p[k] for p in probe]) for k in range(3))
    return episodes, traces, stacked


def summarise(
    cfg: RewardCheckConfig,
    episodes: list[dict[str, Any]],
    traces: dict[str, dict[str, list[float]]],
    xi_r: float | None,
    demo_traj: str,
    env_id: str,
) -> dict[str, Any]:
    success = np.asarray([e["success"] for e in episodes])
    env_ret = np.asarray([e["env_return"] for e in episodes])
    main = np.asarray([e["behaviour"] in dict(BEHAVIOURS) for e in episodes])
    kinds: dict[str, Any] = {}
    for k in cfg.kinds:
        ret = np.asarray([e["learned_return"][k] for e in episodes])
        per_b = {}
        for name in dict.fromkeys(e["behaviour"] for e in episodes):
            m = np.asarray([e["behaviour"] == name for e in episodes])
            per_b[name] = {
                "learned_return_mean": float(ret[m].mean()),
                "learned_return_std": float(ret[m].std()),
                "success_rate": float(success[m].mean()),
                "env_return_mean": float(env_ret[m].mean()),
            }
        means = [per_b[name]["learned_return_mean"] for name, _ in BEHAVIOURS]
        expert_paths = [e["path_spearman"][k] for e in episodes if e["behaviour"] == "expert"
                        and "path_spearman" in e]  # fmt: skip
        off = {n: b["learned_return_mean"] for n, b in per_b.items() if n not in dict(BEHAVIOURS)}
        kinds[k] = {
            "behaviours": per_b,
            "ordered": bool(all(a > b for a, b in zip(means, means[1:], strict=False))),
            # an off-path behaviour (the task not done) outscoring the 30%-noisy expert: PPO may find it
            "exploitable": bool(max(off.values()) > means[1]) if off else None,
            "exploited_by": [n for n, v in off.items() if v > means[1]],
            "gap_expert_30": float(means[0] - means[1]),
            "expert_path_spearman": float(np.nanmean(expert_paths)) if expert_paths else float("nan"),
            # over the four behaviours (the off-path ones would change what earlier checks measured)
            "auc_success": roc_auc(ret[main], success[main].astype(int)),
            "spearman_env_return": spearman(ret[main], env_ret[main]),
        }
    return {
        "config": asdict(cfg),
        "env_id": env_id,
        "demo_traj": demo_traj,
        "xi_r": xi_r,
        "rewards": kinds,
        "episodes": episodes,
        "traces": traces,
    }


def format_reward_check(s: dict[str, Any]) -> str:
    lines = []
    if "probe_r2_relative_target" in s:
        lines.append(
            f"linear probe h -> target position relative to the agent (held-out episodes): "
            f"R^2 {s['probe_r2_relative_target']:.3f}"
        )
    for k, r in s["rewards"].items():
        thr = f" (xi_r {s['xi_r']:.3f})" if k in THRESHOLDED and s["xi_r"] is not None else ""
        lines.append(f"reward {k}{thr}")
        if warning := loose_gate_warning(k, s["xi_r"]):
            lines.append(f"  {warning}")
        lines.append(f"  {'behaviour':<28}{'learned return':>18}{'success':>9}{'env return':>12}")
        for name, b in r["behaviours"].items():
            ret = f"{b['learned_return_mean']:.2f} +- {b['learned_return_std']:.2f}"
            lines.append(f"  {name:<28}{ret:>18}{b['success_rate']:>9.2f}{b['env_return_mean']:>12.1f}")
        if "demonstration_return" in r:  # one episode: the demonstration's own first-person frames
            lines.append(f"  {'the demonstration itself':<28}{r['demonstration_return']:>18.2f}")
        order = "yes" if r["ordered"] else "NO"
        lines.append(
            f"  expert > 30% > 60% > random: {order}   AUC(success) {r['auc_success']:.3f}   "
            f"Spearman(env return) {r['spearman_env_return']:.3f}"
        )
        if r.get("exploitable") is not None:
            which = ", ".join(r["exploited_by"]) or "none"
            lines.append(f"  off-path behaviours above the 30% noisy expert: {which}"
                         f"{'   EXPLOITABLE' if r['exploitable'] else ''}")  # fmt: skip
        if "gap_expert_30" in r:
            lines.append(f"  expert - 30% {r['gap_expert_30']:.2f}   along the expert's path, Spearman of "
                         f"reward and time {r['expert_path_spearman']:.3f}")  # fmt: skip
    return "\n".join(lines)


def verdict(s: dict[str, Any], kind: str) -> tuple[bool, str]:
    """(ordered?, one line) of a reward check for reward ``kind``: what ``tpil imitate`` prints before PPO."""
    r = s["rewards"][kind]
    means = [r["behaviours"][name]["learned_return_mean"] for name, _ in BEHAVIOURS]
    returns = " > ".join(f"{m:.1f}" for m in means) if r["ordered"] else " / ".join(f"{m:.1f}" for m in means)
    line = (f"reward check ({kind}, {s['config']['episodes']} episodes each): expert / 30% / 60% / random "
            f"{returns}, AUC {r['auc_success']:.3f}, expert - 30% {r['gap_expert_30']:.1f}")  # fmt: skip
    if "demonstration_return" in r:
        line += f", the demonstration itself {r['demonstration_return']:.1f}"
    if r.get("exploitable"):
        line += f"; exploitable: {', '.join(r['exploited_by'])} outscore the 30% noisy expert"
    if not r["ordered"]:
        line = ("warning: the reward does not order expert > 30% noisy > 60% noisy > random; PPO may "
                f"optimise something else (try another --demo-traj or --demo-view). {line}")  # fmt: skip
    return bool(r["ordered"]), line


def staged_reward_check(cfg: RewardCheckConfig) -> tuple[dict[str, Any], Path]:
    """``tpil reward-check``'s outputs: the check, with ``reward_check.json`` written into ``cfg.out``
    (default ``RUN/reward-check-DEMO``) only after every check on the output passed. Returns the summary
    and the output directory."""
    ckpt.read_config(cfg.run)
    out_arg = cfg.out or str(Path(cfg.run) / f"reward-check-{cfg.demo}")
    inputs = [cfg.run] + ([cfg.data] if cfg.data else [])
    check_output_dir(out_arg, "reward-check", inputs, cfg.overwrite)
    with Claim(out_arg):  # a second writer is refused before this one's rollouts
        summary = reward_check(cfg)
        out = prepare_output_dir(out_arg, "reward-check", inputs, cfg.overwrite)
        ckpt.write_json(out / "reward_check.json", summary)
    return summary, out
