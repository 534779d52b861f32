"""Give an imitation table's JSON (Table III, the ladder) the per-seed records newer versions keep.

Tables written before ``seed_results`` existed held only each row's mean, std and per-seed success, so a
reproduction whose run folders were gone (another machine) rewrote the table from the folders it had and
lost the other seeds. This rebuilds each seed's record from the file's git history: every committed
version that added exactly one seed to a row gives that seed's continuous reward, PPO time and curve as
the difference of the row's sums before and after. Rows whose seeds all arrived one at a time get
``seed_results``; the others are reported and left as they were (a rerun with their run folders on disk
rebuilds them).

    python scripts/table_seed_results.py results/table3.json [--write]
"""

from __future__ import annotations

import argparse
import json
import subprocess
from pathlib import Path
from typing import Any


def _versions(path: Path) -> list[dict[str, Any]]:
    """The committed versions of ``path``, oldest first, then the working copy."""
    top = Path(
        subprocess.check_output(["git", "rev-parse", "--show-toplevel"], cwd=path.parent, text=True).strip()
    )
    rel = path.resolve().relative_to(top)
    commits = subprocess.check_output(
        ["git", "log", "--reverse", "--format=%H", "--", str(rel)], cwd=top, text=True
    )
    out = []
    for c in commits.split():
        try:
            out.append(
                json.loads(
                    subprocess.check_output(
                        ["git", "show", f"{c}:{rel}"], cwd=top, text=True, stderr=subprocess.DEVNULL
                    )
                )
            )
        except (subprocess.CalledProcessError, ValueError):
            continue
    out.append(json.loads(path.read_text()))
    return out


def _add_seed(known: dict[int, dict[str, Any]], row: dict[str, Any]) -> bool:
    """Derive the one seed of ``row`` that ``known`` lacks; False when that is not possible."""
    new = [s for s in row["seeds"] if s not in known]
    if len(new) != 1 or set(known) - set(row["seeds"]):
        return False
    n, seed = len(row["seeds"]), new[0]
    olds = list(known.values())
    curve = {}
    for step, mean in row["curve"].items():
        have = [r["curve"][step] for r in olds if step in r["curve"]]
        curve[step] = round(mean * (len(have) + 1) - sum(have), 6)
    known[seed] = {
        "success_rate": float(row["success_per_seed"][row["seeds"].index(seed)]),
        "continuous_reward_mean": row["continuous_reward_mean"] * n
        - sum(r["continuous_reward_mean"] for r in olds),
        "train_seconds": row["train_seconds"] - sum(r["train_seconds"] for r in olds),
        "curve": curve,
    }
    return True


def rebuild(path: Path) -> tuple[dict[str, Any], list[str]]:
    versions = _versions(path)
    known: dict[str, dict[int, dict[str, Any]]] = {}
    broken: set[str] = set()
    for v in versions:
        if (v.get("ppo_steps"), v.get("rep_steps")) != (
            versions[-1].get("ppo_steps"),
            versions[-1].get("rep_steps"),
        ):
            continue
        for row in v.get("rows", []):
            slug, k = row["slug"], known.setdefault(row["slug"], {})
            if slug in broken or sorted(k) == sorted(row["seeds"]):
                continue
            if not _add_seed(k, row):
                broken.add(slug)
    final = versions[-1]
    left = []
    for row in final["rows"]:
        rec = known.get(row["slug"], {})
        if row["slug"] in broken or sorted(rec) != sorted(row["seeds"]):
            left.append(row["slug"])
            continue
        row["seed_results"] = {str(s): rec[s] for s in sorted(rec)}
    return final, left


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("table", type=Path)
    ap.add_argument("--write", action="store_true", help="rewrite the file (default: only report)")
    a = ap.parse_args()
    table, left = rebuild(a.table)
    done = [r["slug"] for r in table["rows"] if "seed_results" in r]
    print(f"{a.table}: per-seed records for {len(done)} rows; left as they were: {left or 'none'}")
    if a.write:
        tmp = a.table.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(table, indent=2, sort_keys=True) + "\n")
        tmp.replace(a.table)


if __name__ == "__main__":
    main()
