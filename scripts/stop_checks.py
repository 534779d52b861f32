"""The --stop-on-exploit check of BENCHMARKS.md ("A sweep in an hour"): each stopped run of the progress
sweep beside its full run (the same config without the stop), where one was run.

    python scripts/stop_checks.py [RESULTS]   # default results/

Stopped runs: RESULTS/demos-reward=progress,stop_on_exploit=True/ours-tpv-DATA-TRAJ-s0/imitate.json;
full runs: RESULTS/stop-check/progress-full-DATA-TRAJ/imitate.json. Prints a markdown table.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main() -> None:
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "results")
    stopped_dir = root / "demos-reward=progress,stop_on_exploit=True"
    print(
        "| demonstration | stopped at (share of 1e5) | success, stopped | full run: success, exploit flag "
        "| same verdict |"
    )
    print("|---|---|---|---|---|")
    n = same = within = 0
    for f in sorted(stopped_dir.glob("ours-tpv-*-s0/imitate.json")):
        name = f.parent.name.removeprefix("ours-tpv-").removesuffix("-s0")
        r = json.loads(f.read_text())
        step = r["stopped"]["step"] if r["stopped"] else r["steps_run"]
        full_f = root / "stop-check" / f"progress-full-{name}" / "imitate.json"
        full = "not run"
        verdict = ""
        if full_f.exists():
            fr = json.loads(full_f.read_text())
            flag = "flagged" if (fr.get("reward_exploit") or {}).get("suspected") else "not flagged"
            full = f"{fr['success_rate']:.2f}, {flag}"
            ok = (fr["success_rate"] >= 0.5) == (r["success_rate"] >= 0.5)
            verdict = "yes" if ok else "**no**"
            same += ok
            n += 1
        within += step <= 40_000
        at = f"{step // 1000}k ({step / r['steps']:.1f})"
        print(f"| {name} | {at} | {r['success_rate']:.2f} | {full} | {verdict} |")
    total = len(list(stopped_dir.glob("ours-tpv-*-s0/imitate.json")))
    runs = f"{same} of {n} full runs reach the same verdict"
    print(f"\n{within} of {total} stopped within 40% of the budget; {runs}.")


if __name__ == "__main__":
    main()
