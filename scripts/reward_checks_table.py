"""Markdown table of reward checks, one line per (check, reward): the behaviours' learned returns, whether
they are ordered, the AUC, expert - 30%, and the Spearman of reward and time along the expert's path.

    python scripts/reward_checks_table.py results/reward-check/demos-* [--rewards progress,goal]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("checks", nargs="+", help="reward-check output folders")
    ap.add_argument("--rewards", default="progress,goal")
    a = ap.parse_args()
    print("| check | reward | expert / 30% / 60% / random | ordered | AUC | expert - 30% | path Spearman |")
    print("|---|---|---|---|---|---|---|")
    for folder in a.checks:
        s = json.loads((Path(folder) / "reward_check.json").read_text())
        for k in a.rewards.split(","):
            r = s["rewards"].get(k)
            if r is None:
                continue
            means = " / ".join(f"{b['learned_return_mean']:.1f}" for b in r["behaviours"].values())
            print(
                f"| {Path(folder).name} | {k} | {means} | {'yes' if r['ordered'] else 'no'} | "
                f"{r['auc_success']:.3f} | {r.get('gap_expert_30', float('nan')):.1f} | "
                f"{r.get('expert_path_spearman', float('nan')):.2f} |"
            )


if __name__ == "__main__":
    main()
