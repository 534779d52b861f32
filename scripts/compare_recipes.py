"""One row per demonstration, one column per recipe of ``tpil reproduce --table demos``: success of the
oracle-selected policy / the final one, and whether the exploit flag was raised, read from each recipe's
JSON (``results/demos.json``, ``results/demos-TAG.json``).

    python scripts/compare_recipes.py results/demos.json "results/demos-reward=ordered.json" ...
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def records(path: Path) -> dict[tuple[str, str], dict]:
    d = json.loads(path.read_text())
    return {(r["data"], r["traj"]): r for row in d["rows"] for r in row["demos"]}


def main(paths: list[str]) -> None:
    tables = {Path(p).stem.removeprefix("demos").lstrip("-") or "default": records(Path(p)) for p in paths}
    demos = sorted({k for t in tables.values() for k in t})
    print("| demonstration | " + " | ".join(f"{name}: best / last (exploit?)" for name in tables) + " |")
    print("|---|" + "---|" * len(tables))
    for data, traj in demos:
        cells = []
        for t in tables.values():
            r = t.get((data, traj))
            if r is None:
                cells.append("-")
                continue
            ex = (r.get("reward_exploit") or {}).get("suspected")
            cells.append(f"{r['success_rate']:.2f} / {r['selections']['last']:.2f}{' (yes)' if ex else ''}")
        print(f"| {data} {traj} | " + " | ".join(cells) + " |")
    print()
    for name, t in tables.items():
        s = [r["success_rate"] for r in t.values()]
        half = sum(x >= 0.5 for x in s)
        print(f"{name}: {len(s)} demonstrations, mean {sum(s) / max(len(s), 1):.2f}, {half} reach 0.5")


if __name__ == "__main__":
    main(sys.argv[1:])
