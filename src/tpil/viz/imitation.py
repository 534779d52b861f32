"""Figures of an imitation run: the demonstration's frames above the learned reward and the cosine along
one replayed episode of the best policy, and the success rate over training."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from safetensors.numpy import load_file

from tpil import checkpoint as ckpt
from tpil.rl.replay import replay_episode
from tpil.viz.common import pyplot, save_figure


def plot_imitation(
    out: str | os.PathLike[str], path: str | os.PathLike[str], seed: int = 30_000
) -> dict[str, Any]:
    """One PNG: top, up to 8 frames of the demonstration; bottom left, the learned reward and the cosine
    to the demonstration at every step of one episode of the best policy; bottom right, the evaluation
    success rate against env steps."""

    result = ckpt.read_json(Path(out) / "imitate.json")
    demo = load_file(str(Path(out) / "demo.safetensors"))
    frames = demo.get("demo_frames")
    ep = replay_episode(Path(out), seed)
    plt = pyplot()
    fig = plt.figure(figsize=(9.0, 5.2))
    grid = fig.add_gridspec(2, 8, height_ratios=(1, 2.2))
    shown = 0
    if frames is not None:
        picks = np.unique(np.linspace(0, len(frames) - 1, 8).round().astype(int))
        for k, t in enumerate(picks):
            ax = fig.add_subplot(grid[0, k])
            ax.imshow(frames[t])
            ax.set_title(f"demo t={t}", fontsize=7)
            ax.axis("off")
        shown = len(picks)
    ax = fig.add_subplot(grid[1, :5])
    steps = np.arange(1, len(ep["learned"]) + 1)
    ax.plot(steps, ep["learned"], "o-", ms=3, label=f"learned reward ({ep['reward']})")
    ax.plot(steps, ep["cosine"], "--", label="cos(h_t, h_demo_t)")
    if ep["xi_r"] is not None:
        ax.axhline(ep["xi_r"], color="grey", lw=0.8, label=f"xi_r {ep['xi_r']:.3f}")
    ax.set_xlabel("env step")
    ax.set_title(
        f"one episode of the best policy ({'success' if ep['success'] else 'no success'})", fontsize=9
    )
    ax.legend(fontsize=7)
    ax2 = fig.add_subplot(grid[1, 5:])
    hist = result.get("history", [])[:-1]
    ax2.plot([h["step"] for h in hist], [h["success_rate"] for h in hist], "o-")
    ax2.set_ylim(-0.02, 1.02)
    ax2.set_xlabel("env steps")
    ax2.set_title(f"evaluation success (final {result['success_rate']:.2f})", fontsize=9)
    fig.tight_layout()
    return {"path": str(save_figure(fig, path)), "demo_frames_shown": shown, "episode_steps": len(steps),
            "episode_success": ep["success"], "curve_points": len(hist)}  # fmt: skip
