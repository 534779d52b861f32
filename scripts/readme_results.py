"""The "Results at a glance" of README.md and BENCHMARKS.md, built from the JSON in results/ (never typed
by hand):

    python scripts/readme_results.py          # rewrite the block between <!-- RESULTS --> markers in both
    python scripts/readme_results.py --check  # exit 1 when a file's block is not what results/ gives

tests/test_readme.py runs the check, so a result that changes without the two files fails the tests.
"""

from __future__ import annotations

import json
import re
import statistics
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def default_sweep() -> str:
    """The folder of the demonstration sweep whose recipe is today's default (the report's own test), one
    imitate.json per demonstration and seed."""
    from tpil.report import is_default_recipe

    for f in sorted((ROOT / "results").glob("demos*.json")):
        if is_default_recipe(json.loads(f.read_text()).get("recipe")):
            return f.stem
    raise SystemExit("results/: no demos table of the default recipe")


DEFAULT_SWEEP = default_sweep()
DATASETS = (("panda", "data/panda.h5"), ("panda-fig5", "data/panda-fig5.h5"),
            ("panda-heldout", "data/panda-heldout.h5, held out"))  # fmt: skip
# the BENCHMARKS.md section of each row (GitHub's anchors of its headings; tests/test_readme.py checks them)
SECTIONS = {
    "table1": "tables-i-and-ii-on-the-data-of-the-imitation-issue-issue-11",
    "sweep": "imitation-from-demonstrations-nobody-tuned-on-issue-40-panda-third-person",
    "demo": "the-demos-spread",
    "table3": "table-iii-panda-3-ppo-seeds-for-every-row-but-the-extra-cosine-row",
    "blockworld/table3": "imitation-issue-9-block-world-the-ladder-the-reward-check-table-iii",
    "fig5": "fig-5-panda-success-against-the-number-of-training-trajectories",
    "metaworld": "the-demonstration-sweep-with-temporalots-reward-issue-43",
}


def source(key: str, path: str) -> str:
    """The row's last cell: its results file and its BENCHMARKS.md section."""
    return f"`results/{path}`, [BENCHMARKS](BENCHMARKS.md#{SECTIONS[key]})"


MARK = re.compile(r"<!-- RESULTS -->\n.*?<!-- /RESULTS -->", re.S)


def _read(name: str) -> Any:
    return json.loads((ROOT / "results" / name).read_text())


def table1() -> list[str]:
    rows = {r["row"]: r for r in _read("table1.json")["rows"]}
    ours, tcn = rows["ours 8-d v"], rows["multi-view TCN"]
    n = len(ours["per_seed"])
    return [
        f"| alignment error, Panda, training rig (Table I, {n} seeds; lower is better) | "
        f"{ours['alignment_error_mean']:.4f} | {tcn['alignment_error_mean']:.4f} | "
        f"{ours['paper']:.3f} / {tcn['paper']:.3f} | {source('table1', 'table1.json')} |",
        f"| alignment error, 9 cameras the training never saw | {ours['unseen_alignment_error_mean']:.4f} | "
        f"{tcn['unseen_alignment_error_mean']:.4f} | - | {source('table1', 'table1.json')} |",
    ]


def sweep() -> list[str]:
    folder = ROOT / "results" / DEFAULT_SWEEP
    by_data: dict[tuple[str, int], list[float]] = {}
    for f in sorted(folder.glob("ours-tpv-*-s*/imitate.json")):
        r = json.loads(f.read_text())
        data = Path(r["config"]["run"]).name.removeprefix("ours-").rsplit("-", 1)[0]
        by_data.setdefault((data, int(r["config"]["seed"])), []).append(float(r["success_rate"]))
    lines = []
    for stem, label in DATASETS:
        for seed in sorted(s for d, s in by_data if d == stem):
            xs = by_data[(stem, seed)]
            lines.append(
                f"| imitation from one third-person demonstration, `{label}` (PPO seed {seed}): success, "
                f"mean over {len(xs)} demonstrations ({sum(x >= 0.5 for x in xs)} reach 0.5) | "
                f"{statistics.fmean(xs):.2f} | - | - | {source('sweep', DEFAULT_SWEEP + '/')} |"
            )
    return lines


def _success(row: dict[str, Any] | None) -> str:
    if row is None:
        return "-"
    std = f" +- {row['success_std']:.2f}" if len(row["success_per_seed"]) > 1 else ""
    return f"{row['success_mean']:.2f}{std}"


def table3(
    name: str = "table3.json", env: str = "Panda", key: str = "panda", default_name: str = ""
) -> list[str]:
    """Table III's rows under today's default reward, policy and observation (where recorded; from
    ``default_name`` where that table exists, a table of another PPO budget), then the superseded
    ``progress`` ones and the paper's numbers from ``name``."""
    from tpil.reproduce.rows import OBS_SLUG, default_obs
    from tpil.rl.presets import PRESETS

    base = {r["slug"]: r for r in _read(name)["rows"]}
    rows, name_default, budget = dict(base), name, ""
    if default_name and (ROOT / "results" / default_name).exists():
        other = _read(default_name)
        rows |= {r["slug"]: r for r in other["rows"]}
        name_default, budget = default_name, _budget(other.get("ppo_steps"))
    preset = PRESETS["default"]
    default = f"{preset['reward']}{OBS_SLUG[default_obs(key)]}-w{preset['policy_width']}"
    lines = []
    for view, ours_slug, tcn_slug in (
        ("third", "ours-tpv", "tcn-multi-tpv"),
        ("first", "ours-fpv", "tcn-single-fpv"),
    ):
        ours, tcn = rows.get(f"{ours_slug}-{default}"), rows.get(f"{tcn_slug}-{default}")
        if ours is None:
            continue
        paper = f"{base[ours_slug]['paper'][0]:.2f} / {base[tcn_slug]['paper'][0]:.2f}"
        lines.append(f"| Table III, {env}, {view}-person ({len(ours['success_per_seed'])} PPO seed(s), the "
                     f"default reward{budget}) | {_success(ours)} | {_success(tcn)} | "
                     f"{paper} | {source(name.removesuffix('.json'), name_default)} |")  # fmt: skip
    ours, tcn = base["ours-tpv-progress-w64"], base["tcn-multi-tpv-progress-w64"]
    paper = f"{base['ours-tpv']['paper'][0]:.2f} / {base['tcn-multi-tpv']['paper'][0]:.2f}"
    return lines + [
        f"| Table III, {env}, third-person ({len(ours['success_per_seed'])} PPO seeds, the superseded "
        f"`progress` reward) | {_success(ours)} | {_success(tcn)} | {paper} | "
        f"{source(name.removesuffix('.json'), name)} |"
    ]


def _budget(steps: int | None) -> str:
    """``, 1e5 PPO steps`` for a table of another PPO budget than its env's first, else nothing."""
    return f", {steps:.0e} PPO steps".replace("e+0", "e") if steps else ""


def fig5() -> list[str]:
    """Fig. 5 under today's default reward (``fig5.json``, where recorded), then the superseded records
    (``fig5-REWARD.json``)."""
    from tpil.rl.presets import PRESETS

    lines = []
    for f in sorted((ROOT / "results").glob("fig5*.json"), key=lambda p: p.stem != "fig5"):
        t = json.loads(f.read_text())
        points, reward = t["points"], t["reward"]
        counts = ", ".join(str(p["train_trajectories"]) for p in points)
        successes = ", ".join(f"{p['success_mean']:.2f}" for p in points)
        runs = sorted({len(p["success_per_run"]) for p in points}) if f.stem == "fig5" else []
        per = f", {'/'.join(map(str, runs))} demonstration(s) each" if runs else ""
        what = ("the default reward" if f.stem == "fig5" and reward == PRESETS["default"]["reward"]
                else f"the `{reward}` reward of its time, superseded")  # fmt: skip
        lines.append(f"| Fig. 5, Panda: success at {counts} training trajectories ({what}{per}) | "
                     f"{successes} | - | 0.33 at 8 | {source('fig5', f.name)} |")  # fmt: skip
    return lines


def demo_spread() -> list[str]:
    runs = sorted((ROOT / "results" / "demo-spread").glob("seed-*/imitate.json"))
    xs = [float(json.loads(f.read_text())["success_rate"]) for f in runs]
    if not xs:
        return []
    return [f"| `tpil demo` over {len(xs)} PPO seed(s): ours' success, lowest to highest | "
            f"{min(xs):.2f} to {max(xs):.2f} | - | - | {source('demo', 'demo-spread/')} |"]  # fmt: skip


def metaworld(task: str = "drawer-open-v3", sweep: str = "imitate-ppo-ar3-fs4-tot") -> list[str]:
    """Meta-World's demonstration sweep: ours' and multi-view TCN's mean success over the demonstrations
    that ran (one PPO seed each), beside the same demonstrations' blind replay."""
    folder = ROOT / "results" / "metaworld" / task / sweep
    blind = _read(f"metaworld/{task}/replay.json")["success"]
    means = {}
    for rep in ("ours", "tcn-multi"):
        xs = [float(json.loads(f.read_text())["success_rate"])
              for f in sorted(folder.glob(f"{rep}-tpv-*-s0/imitate.json"))]  # fmt: skip
        means[rep] = f"{statistics.fmean(xs):.2f} ({len(xs)} of {len(blind)})" if xs else "-"
    path = f"metaworld/{task}/{sweep}/"
    return [f"| imitation on Meta-World {task} from one third-person demonstration (TemporalOT's reward, PPO "
            f"seed 0): success, mean over {len(blind)} demonstrations (their blind replay: "
            f"{statistics.fmean(blind.values()):.2f}) | {means['ours']} | {means['tcn-multi']} | - | "
            f"{source('metaworld', path)} |"]  # fmt: skip


def block() -> str:
    head = ["| result | ours 8-d v | multi-view TCN | paper (ours / TCN) | from |", "|---|---|---|---|---|"]
    bw = table3("blockworld/table3.json", "block world", "blockworld", "blockworld/t3-1e5/table3.json")
    rows = table1() + sweep() + demo_spread() + table3() + bw + metaworld()
    return "\n".join(head + rows + fig5())


def main(argv: list[str]) -> int:
    table, stale = block(), []
    for name in ("README.md", "BENCHMARKS.md"):
        path = ROOT / name
        text = path.read_text()
        if not MARK.search(text):
            print(f"{name}: no <!-- RESULTS --> block", file=sys.stderr)
            return 2
        new = MARK.sub(lambda m: f"<!-- RESULTS -->\n{table}\n<!-- /RESULTS -->", text)
        if new != text:
            stale.append(name)
            if "--check" not in argv:
                path.write_text(new)
    if "--check" in argv and stale:
        names = ", ".join(stale)
        print(f"{names}: the results are stale: run python scripts/readme_results.py", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
