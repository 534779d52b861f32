"""Per-seed records of the imitation tables: what a table keeps of one run, and a row's summary over its
seeds."""

from __future__ import annotations

from typing import Any

import numpy as np

from tpil.reproduce.rows import Row


def seed_record(result: dict[str, Any]) -> dict[str, Any]:
    """What a table keeps of one (row, seed) run: its success, continuous reward, PPO time and the
    evaluation success along training (the history's last entry repeats the final step)."""
    curve = {str(int(h["step"])): float(h["success_rate"]) for h in result.get("history", [])[:-1]}
    return {"success_rate": float(result["success_rate"]),
            "continuous_reward_mean": float(result["continuous_reward_mean"]),
            "train_seconds": float(result.get("train_seconds", 0.0)), "curve": curve}  # fmt: skip


def summarise_rows(
    rows: list[Row], results: dict[str, dict[int, dict[str, Any]]], kept: dict[str, Any] | None = None
) -> list[dict[str, Any]]:
    """One table row per row with results (``results``: slug -> seed -> :func:`seed_record`); a row with
    none that ``kept`` holds (an older table's row without per-seed records) is carried over as it was."""
    table = []
    for row in rows:
        per = results.get(row.slug, {})
        if not per:
            if kept and row.slug in kept:
                table.append(kept[row.slug])
            continue
        succ = [r["success_rate"] for r in per.values()]
        cont = [r["continuous_reward_mean"] for r in per.values()]
        curves: dict[int, list[float]] = {}
        for r in per.values():
            for step, rate in r["curve"].items():
                curves.setdefault(int(step), []).append(float(rate))
        table.append(
            {
                "row": row.name,
                "slug": row.slug,
                "seeds": sorted(per),
                "success_mean": float(np.mean(succ)),
                "success_std": float(np.std(succ)),
                "success_per_seed": succ,
                "continuous_reward_mean": float(np.mean(cont)),
                "continuous_reward_std": float(np.std(cont)),
                "curve": {str(k): float(np.mean(v)) for k, v in sorted(curves.items())},
                "train_seconds": float(sum(r["train_seconds"] for r in per.values())),
                "seed_results": {str(k): per[k] for k in sorted(per)},
            }
        )
    return table
