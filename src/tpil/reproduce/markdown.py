"""The reproduction tables as markdown (what ``tpil reproduce`` prints and BENCHMARKS.md holds)."""

from __future__ import annotations

from typing import Any

from tpil.rl.config import PRESETS

# the reward check's table (BENCHMARKS.md's and the report's): one row per reward of a check
CHECK_BEHAVIOURS = ("expert", "expert, 30% random actions", "expert, 60% random actions", "random")
REWARD_CHECK_HEAD = ("reward", "expert", "30% random", "60% random", "random", "ordered",
                     "AUC (success)", "Spearman (env return)")  # fmt: skip


def reward_check_rows(summary: dict[str, Any]) -> list[list[str]]:
    """The cells of :data:`REWARD_CHECK_HEAD` for every reward of a ``reward_check.json``: the learned
    return of the four behaviours, whether their order holds, the AUC and the Spearman correlation."""
    rows = []
    for kind, r in summary["rewards"].items():
        means = [f"{r['behaviours'][b]['learned_return_mean']:.1f}" for b in CHECK_BEHAVIOURS]
        rows.append([kind, *means, "yes" if r["ordered"] else "NO", f"{r['auc_success']:.3f}",
                     f"{r['spearman_env_return']:.3f}"])  # fmt: skip
    return rows


def format_markdown(summary: dict[str, Any]) -> str:
    n = len(summary["seeds"])
    unseen = bool(summary.get("unseen_data"))
    head = f"| row | ours (mean +- std over {n} seeds) | per seed | paper |"
    rule = "|---|---|---|---|"
    if unseen:
        head += (
            " unseen cameras | unseen / rig | v -> camera | h -> camera | h -> time R^2 | v-swap / recon "
            "| camera's share of h, unseen |"
        )
        rule += "---|---|---|---|---|---|---|"
    off_path = any("off_path" in r for r in summary["rows"])
    if off_path:
        head += " off-path decay (ceiling) | false matches |"
        rule += "---|---|"
    lines = [head, rule]
    for r in summary["rows"]:
        seeds = ", ".join(f"{e:.4f}" for e in r["per_seed"])
        line = (f"| {r['row']} | {r['alignment_error_mean']:.4f} +- {r['alignment_error_std']:.4f} | {seeds} "
                f"| {r['paper']:.4f} |")  # fmt: skip
        if unseen and "probes" in r:
            p = {
                k: float("nan") if v["mean"] is None else v["mean"] for k, v in r["probes"].items()
            }  # JSON null
            ratio = p["view_swap_mse"] / p["recon_mse"] if p["recon_mse"] == p["recon_mse"] else float("nan")
            u = r.get("unseen_probes", {}).get("h_camera_share", {}).get("mean")
            share = float("nan") if u is None else u
            line += (f" {r['unseen_alignment_error_mean']:.4f} +- {r['unseen_alignment_error_std']:.4f} "
                     f"| {r['unseen_over_rig']:.2f}x | {_cell(p['v_to_camera_accuracy'])} "
                     f"| {_cell(p['h_to_camera_accuracy'])} | {_cell(p['h_to_time_r2'])} "
                     f"| {_cell(ratio, 2)} | {_cell(share)} |")  # fmt: skip
        elif unseen:
            line += " - |" * 7
        if off_path:
            line += _off_path_cells(r.get("off_path"))
        lines.append(line)
    return "\n".join(lines)


def _off_path_cells(p: dict[str, Any] | None) -> str:
    """Decay (its ceiling) and false matches, means over the seeds; - where the env has no probe."""
    if not p:
        return " - | - |"
    ceiling = f" ({p['decay_ceiling']['mean']:.2f})" if "decay_ceiling" in p else ""
    false = f"{p['false_match_rate']['mean']:.3f}" if "false_match_rate" in p else "-"
    return f" {p['decay_spearman']['mean']:.3f}{ceiling} | {false} |"


def _cell(x: float, digits: int = 3) -> str:
    return "-" if x != x else f"{x:.{digits}f}"  # nan: the model has no v (or no decoder)


def fig5_runs(point: dict[str, Any]) -> list[float]:
    """A Fig. 5 point's success per run: one a demonstration (``success_per_run``), or one a PPO seed in
    tables made before Fig. 5 took several demonstrations (``success_per_seed``)."""
    return list(point.get("success_per_run", point.get("success_per_seed", [])))


def format_imitation_table(summary: dict[str, Any]) -> str:
    if summary["table"] == "fig5":
        head = "| training trajectories | success (mean) | per run | continuous reward |"
        lines = [head, "|---|---|---|---|"]
        for p in summary["points"]:
            reward = p.get("continuous_reward_mean")
            runs = fig5_runs(p)
            lines.append(f"| {p['train_trajectories']} | {p['success_mean']:.2f} | "
                         f"{', '.join(f'{s:.2f}' for s in runs)} | "
                         f"{'-' if reward is None else f'{reward:.1f}'} |")  # fmt: skip
        return "\n".join(lines)
    if summary["table"] == "ladder":
        every = int(summary.get("ppo_steps", 100_000)) // 5  # five points along the budget
        marks = [every * i for i in range(1, 6)]
        head = "| row | final success (mean +- std over its seeds) | per seed | evaluation success at "
        head += " / ".join(f"{m // 1000}k" for m in marks) + " steps (mean over seeds) |"
        lines = [head, "|---|---|---|---|"]
        for r in summary["rows"]:
            curve = {int(k): v for k, v in r["curve"].items()}
            pts = " / ".join(f"{curve[k]:.2f}" if k in curve else "-" for k in marks)
            lines.append(f"| {r['row']} | {r['success_mean']:.2f} +- {r['success_std']:.2f} | "
                         f"{', '.join(f'{s:.2f}' for s in r['success_per_seed'])} | {pts} |")  # fmt: skip
        return "\n".join(lines)
    head = "| row | success (mean +- std over its seeds) | per seed | continuous reward |"
    if summary["table"] == "3":
        head += f" paper ({summary['paper_column']}) |"
    lines = [head, "|---|---|---|---|" + ("---|" if summary["table"] == "3" else "")]
    for r in summary["rows"]:
        line = (
            f"| {r['row']} | {r['success_mean']:.2f} +- {r['success_std']:.2f} | "
            f"{', '.join(f'{s:.2f}' for s in r['success_per_seed'])} | "
            f"{r['continuous_reward_mean']:.1f} +- {r['continuous_reward_std']:.1f} |"
        )
        if summary["table"] == "3":
            p = r["paper"]
            line += f" {p[0]:.2f} / {p[1]:.1f} +- {p[2]:.2f} |" if p else " - |"
        lines.append(line)
    if summary["table"] == "3":
        lines.append(PRESET_NOTE)
    return "\n".join(lines)


PRESET_NOTE = (
    "\nRows that name no reward and no policy run the paper's settings (`tpil imitate --preset paper`: the "
    "thresholded time-indexed reward, an MLP as wide as its input); the others name what they change. "
    f"`tpil imitate`'s default is the {PRESETS['default']['reward']} reward with a "
    f"{PRESETS['default']['policy_width']}-{PRESETS['default']['policy_width']} policy."
)


def format_demos_table(summary: dict[str, Any]) -> str:
    """The markdown table: one line per row, then each row's demonstrations."""
    head = "| row | demonstrations | success mean | median | reach 0.5 | final policy (mean) | "
    lines = [head + "learned-return selection (mean) | beats TCN on |", "|---|---|---|---|---|---|---|---|"]
    for r in summary["rows"]:
        p = r.get("paired")
        vs = f"{p['wins']} of {p['n']}" if p else "-"
        last = "-" if r["last_mean"] is None else f"{r['last_mean']:.2f}"
        lr = "-" if r["learned-return_mean"] is None else f"{r['learned-return_mean']:.2f}"
        lines.append(f"| {r['row']} | {r['n']} | {r['success_mean']:.2f} | {r['success_median']:.2f} | "
                     f"{r['at_least_half']} of {r['n']} | {last} | {lr} | {vs} |")  # fmt: skip
    for r in summary["rows"]:
        per = ", ".join(f"{d['data']}/{d['traj']} {d['success_rate']:.2f}" for d in r["demos"])
        lines.append(f"\n{r['row']}: {per}")
    return "\n".join(lines)
