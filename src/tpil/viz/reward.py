"""Plots of learned rewards (matplotlib, no display needed), and ``tpil reward-check``, which draws one."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from tpil.rl.check_config import RewardCheckConfig
from tpil.rl.reward_check import format_reward_check, staged_reward_check
from tpil.viz.common import pyplot, save_figure


def plot_reward_traces(summary: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """Per-step learned reward along the first expert and the first random episode of a reward check,
    one panel per reward kind. Written to a temporary name, then renamed."""
    plt = pyplot()

    traces = summary["traces"]
    kinds = list(summary["rewards"])
    fig, axes = plt.subplots(1, len(kinds), figsize=(4.2 * len(kinds), 3.2), squeeze=False)
    for ax, kind in zip(axes[0], kinds, strict=True):
        for name, style in (("expert", "-"), ("random", "--")):
            if name in traces and kind in traces[name]:
                ys = traces[name][kind]
                ax.plot(range(1, len(ys) + 1), ys, style, label=f"{name} (return {sum(ys):.1f})")
        ax.set_title(f"reward: {kind}")
        ax.set_xlabel("env step")
        ax.set_ylabel("learned reward")
        ax.legend(fontsize=8)
    fig.suptitle(f"demonstration {summary['demo_traj']} ({summary['config']['demo']})", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_fig5(summary: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """The paper's Fig. 5: third-person imitation success against the number of training trajectories,
    the mean with each run (a demonstration; a PPO seed in tables made before) as a dot."""
    plt = pyplot()

    pts = summary["points"]
    xs = [p["train_trajectories"] for p in pts]
    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    ax.plot(xs, [p["success_mean"] for p in pts], "o-", label="ours (third-person), mean")
    for p in pts:
        runs = p.get("success_per_run", p.get("success_per_seed", []))
        ax.scatter([p["train_trajectories"]] * len(runs), runs, s=10, c="k")
    ax.set_xlabel("training trajectories")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xticks(xs)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def run_reward_check(cfg: RewardCheckConfig) -> None:
    """``tpil reward-check``: the check's JSON, the plot of its traces, and its table."""
    summary, out = staged_reward_check(cfg)
    plot_reward_traces(summary, out / "reward_trace.png")
    print(format_reward_check(summary))
    print(f"wrote {out}/reward_check.json and reward_trace.png")
