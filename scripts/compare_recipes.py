"""One row per demonstration, one column per recipe of ``tpil reproduce --table demos``: success of the
oracle-selected policy / the final one, and whether the exploit flag was raised. Each recipe is its JSON
(``results/demos.json``, ``results/demos-TAG.json``) or its folder of runs (``results/demos-TAG``, read from
each run's ``imitate.json``: the table of runs that several lanes made side by side). Seeds other than 0
(the folder's ``*-sN`` runs) are their own columns.

    python scripts/compare_recipes.py "results/demos-reward=ordered" "results/demos-advance=furthest" ...
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

Records = dict[tuple[str, str], dict[str, Any]]
ROOT = Path(__file__).resolve().parents[1]


def flags_today() -> dict[str, dict[str, Any]]:
    """Each recorded run's exploit flag under today's rule (scripts/exploit_flags.py), by run folder."""
    f = ROOT / "results" / "exploit_flags.json"
    if not f.exists():
        return {}
    return {r["run"]: {"suspected": r["flag_now"]} for r in json.loads(f.read_text())["runs"]}


def record(best: float, last: float, exploit: dict[str, Any] | None) -> dict[str, Any]:
    return {"best": best, "last": last, "exploit": (exploit or {}).get("suspected")}


def from_json(path: Path) -> Records:
    d = json.loads(path.read_text())
    out = {}
    for row in d["rows"]:
        for r in row["demos"]:
            out[(r["data"], r["traj"])] = record(
                r["success_rate"], r["selections"]["last"], r.get("reward_exploit")
            )
    return out


def from_folder(path: Path, seed: int) -> Records:
    """A folder's runs; a run recorded before today's exploit rule takes its flag from
    results/exploit_flags.json."""
    out, today = {}, flags_today()
    for f in sorted(path.glob(f"ours-tpv-*-s{seed}/imitate.json")):
        r = json.loads(f.read_text())
        data = Path(r["config"]["run"]).name.removeprefix("ours-").rsplit("-", 1)[0]
        last = r["selections"]["last"]["success_rate"]
        ex = r.get("reward_exploit") or {}
        if ex.get("demonstration_return") is None:  # flagged by the rule of its time
            ex = today.get(str(f.parent.resolve().relative_to(ROOT)), ex)
        out[(data, r["demo_traj"])] = record(r["success_rate"], last, ex)
    return out


def tables(paths: list[str]) -> dict[str, Records]:
    out: dict[str, Records] = {}
    for p in map(Path, paths):
        name = p.name.removesuffix(".json").removeprefix("demos").lstrip("-") or "default"
        if p.is_dir():
            seeds = sorted({int(d.name.rsplit("-s", 1)[1]) for d in p.glob("ours-tpv-*-s*")})
            for s in seeds:
                out[name if s == 0 else f"{name} (PPO seed {s})"] = from_folder(p, s)
        else:
            out[name] = from_json(p)
    return out


def markdown(paths: list[str]) -> str:
    """The table, then one summary line per recipe (its mean, how many reach 0.5, how many were flagged,
    how far the final policy is from the chosen one)."""
    ts = tables(paths)
    demos = sorted({k for t in ts.values() for k in t})
    lines = ["| demonstration | " + " | ".join(f"{name}: best / last (exploit?)" for name in ts) + " |",
             "|---|" + "---|" * len(ts)]  # fmt: skip
    for data, traj in demos:
        cells = []
        for t in ts.values():
            r = t.get((data, traj))
            cells.append(
                "-" if r is None else f"{r['best']:.2f} / {r['last']:.2f}{' (yes)' if r['exploit'] else ''}"
            )
        lines.append(f"| {data} {traj} | " + " | ".join(cells) + " |")
    lines.append("")
    for name, t in ts.items():
        s = [r["best"] for r in t.values()]
        half = sum(x >= 0.5 for x in s)
        gap = max((abs(r["best"] - r["last"]) for r in t.values()), default=0.0)
        flagged = sum(bool(r["exploit"]) for r in t.values())
        mean = sum(s) / max(len(s), 1)
        lines.append(f"{name}: {len(s)} demonstrations, mean {mean:.2f}, {half} reach 0.5, {flagged} "
                     f"flagged, final policy within {gap:.2f} of the chosen one")  # fmt: skip
    return "\n".join(lines)


def main(paths: list[str]) -> None:
    print(markdown(paths))


if __name__ == "__main__":
    main(sys.argv[1:])
