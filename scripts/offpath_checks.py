"""The reward checks of the demonstration sweep, one line per demonstration: for each reward its AUC and
whether an off-path behaviour outscores the 30%-noisy expert (``exploitable``, and by which), then how
often that verdict agrees with PPO's outcome (success below 0.5) in each recipe's demos table.

    python scripts/offpath_checks.py results/reward-check/demos32-* \
        --tables progress=results/demos-reward=progress.json ordered=results/demos-reward=ordered.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

SHORT = {"off path: hand 4 cm beside the expert's": "beside", "off path: expert stops halfway": "halfway",
         "off path: empty gripper at the lift point": "empty lift"}  # fmt: skip
REWARDS = ("progress", "ordered", "ot", "temporal-ot")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("checks", nargs="+")
    ap.add_argument("--tables", nargs="*", default=[], help="REWARD=demos JSON")
    a = ap.parse_args()
    verdicts: dict[tuple[str, str], dict[str, bool]] = {}
    print("| demonstration | " + " | ".join(f"{k}: AUC, exploitable by" for k in REWARDS) + " |")
    print("|---|" + "---|" * len(REWARDS))
    for folder in a.checks:
        s = json.loads((Path(folder) / "reward_check.json").read_text())
        data = Path(str(s["config"]["run"])).name.removeprefix("ours-").rsplit("-", 1)[0]
        cells = []
        for k in REWARDS:
            r = s["rewards"].get(k)
            if r is None:
                cells.append("-")
                continue
            by = ", ".join(SHORT.get(n, n) for n in r.get("exploited_by", [])) or "none"
            cells.append(f"{r['auc_success']:.2f}, {by}")
            off = [b["learned_return_mean"] for n, b in r["behaviours"].items() if n in SHORT]
            above = bool(off) and max(off) > r["behaviours"]["expert"]["learned_return_mean"]
            mine = verdicts.setdefault((data, s["demo_traj"]), {})
            mine |= {k: bool(r["exploitable"]), k + "+expert": above}
        print(f"| {data} {s['demo_traj']} | " + " | ".join(cells) + " |")
    print()
    for item in a.tables:
        reward, _, path = item.partition("=")
        t = json.loads(Path(path).read_text())
        for crit in ("", "+expert"):
            done = [d for row in t["rows"] for d in row["demos"] if (d["data"], d["traj"]) in verdicts]
            pairs = [(verdicts[(d["data"], d["traj"])][reward + crit], d["success_rate"] < 0.5) for d in done]
            agree = sum(x == y for x, y in pairs)
            what = "above the 30% noisy expert" if not crit else "above the expert itself"
            print(
                f"{reward}, an off-path behaviour {what}: agrees with PPO's failure on {agree} of "
                f"{len(pairs)} "
                f"demonstrations (flagged {sum(x for x, _ in pairs)}, failed {sum(y for _, y in pairs)})"
            )


if __name__ == "__main__":
    main()
