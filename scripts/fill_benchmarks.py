"""Regenerate the tables of BENCHMARKS.md between their markers from the results JSON on disk:

    python scripts/fill_benchmarks.py          # TABLE1_, TABLE2_, LADDER_, TABLE3_, REWARD_, FIG5_, BW_, ...
    python scripts/fill_benchmarks.py --check  # exit 1 when a table is not what the files give

Every figure in those tables comes from a result file; this keeps the markdown and the files in step
(tests/test_readme.py runs the check).
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from compare_recipes import markdown as recipes_table
from exploit_flags import table as exploit_table

from tpil.reproduce.markdown import (
    REWARD_CHECK_HEAD,
    format_imitation_table,
    format_markdown,
    reward_check_rows,
)

ROOT = Path(__file__).resolve().parents[1]


REPS = {"ours": "ours 8-d v", "tcn-multi": "multi-view TCN", "tcn-single": "single-view TCN"}


def reward_table(env_prefix: str = "panda") -> str:
    """REWARD_TABLE / BW_REWARD_TABLE: every reward check of results/reward-check/ENV-REP-DEMO, one row per
    reward (:func:`tpil.reproduce.markdown.reward_check_rows`)."""
    head = ["representation", "demo", *REWARD_CHECK_HEAD]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    found = []
    for f in (ROOT / "results" / "reward-check").glob("*/reward_check.json"):
        env, _, rest = f.parent.name.partition("-")
        rep, _, demo = rest.rpartition("-")
        if env != env_prefix or rep not in REPS:
            continue
        found.append(
            (list(REPS).index(rep), demo != "tpv", REPS[rep], demo.upper(), json.loads(f.read_text()))
        )
    for *_, rep, demo, s in sorted(found, key=lambda x: (x[0], x[1])):
        lines += ["| " + " | ".join([rep, demo, *cells]) + " |" for cells in reward_check_rows(s)]
    return "\n".join(lines)


def unseen_detail(summary: dict) -> str:
    """Table I's rows on the unseen rig: every seed, and the probes of the codes there."""
    lines = ["| model | unseen rig, per seed | h -> camera | h -> time R^2 | v -> camera | recon MSE |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    for r in summary["rows"]:
        p = {k: float("nan") if v["mean"] is None else v["mean"] for k, v in r["unseen_probes"].items()}
        cells = [f"{p[k]:.3f}" if p[k] == p[k] else "-" for k in
                 ("h_to_camera_accuracy", "h_to_time_r2", "v_to_camera_accuracy")]  # fmt: skip
        recon = f"{p['recon_mse']:.4f}" if p["recon_mse"] == p["recon_mse"] else "-"
        seeds = ", ".join(f"{e:.4f}" for e in r["unseen_per_seed"])
        lines.append(f"| {r['row']} | {seeds} | {' | '.join(cells)} | {recon} |")
    return "\n".join(lines)


def representation_tables() -> dict[str, str]:
    """TABLE1_TABLE, TABLE1_UNSEEN and TABLE2_TABLE from tables that keep their seeds (``seed_results``)."""
    fills = {}
    for marker, name in (("TABLE1_TABLE", "table1.json"), ("TABLE2_TABLE", "table2.json")):
        f = ROOT / "results" / name
        summary = json.loads(f.read_text()) if f.exists() else {}
        if not summary.get("rows") or "seed_results" not in summary["rows"][0]:
            continue
        fills[marker] = format_markdown(summary)
        if summary.get("unseen_data") and all("unseen_probes" in r for r in summary["rows"]):
            fills["TABLE1_UNSEEN"] = unseen_detail(summary)
    return fills


# the recipes of issue 40's table: issue 32's first rules, the default, and the default with --off-gate hold
ISSUE40 = ("demos-reward=ordered", "demos-advance=furthest", "demos-advance=furthest,off_gate=hold")


def _run_settings(*extra: str) -> dict[str, object]:
    """The settings a runs table names (and ``extra`` ones), with tpil imitate's defaults (the default
    preset's where it sets them): a run shows those it sets away from them, its demonstration whenever it
    names one, and its observation always (its default is the env's)."""
    from dataclasses import fields

    from tpil.rl.config import ImitateConfig
    from tpil.rl.presets import DEFAULT_LOG_STD_INIT, PRESETS

    # frame_stack and log_std_init default to the env's: shown where they differ from tpil's own envs'
    defaults = {f.name: f.default for f in fields(ImitateConfig)} | PRESETS["default"]
    defaults |= {"frame_stack": 1, "log_std_init": DEFAULT_LOG_STD_INIT}
    names = ("obs", "frame_stack", "steps", "learning_rate", "n_steps", "policy_width", "demo_traj", *extra)
    return {k: defaults[k] for k in names}


RUN_SETTINGS = _run_settings()
# Meta-World's ladder (issue 43) varies the learner too
LEARNER_SETTINGS = _run_settings(
    "algo", "n_envs", "action_repeat", "td_steps", "gradient_steps", "log_std_init", "reward"
)


def runs_table(
    folder: Path, pattern: str = "*/imitate.json", settings: dict[str, object] = RUN_SETTINGS
) -> str:
    """One row per imitate.json under ``folder``: its ``settings``, the kept policy's success (the last
    one's beside it), the evaluations' curve, its speed and its training's wall time (BW_LADDER2_TABLE,
    DEMO_SPREAD_TABLE, MW_LADDER_TABLE)."""
    head = ("| run | settings | success (kept / last policy) | evaluations (step: success) | env steps/s | "
            "training |\n|---|---|---|---|---|---|")  # fmt: skip
    rows = [head]
    for f in sorted(folder.glob(pattern)):
        r = json.loads(f.read_text())
        c = r["config"]
        shown = ", ".join(f"{k} {c[k]}" for k, v in settings.items() if c.get(k) is not None
                          and (v is None or c[k] != v)) or "-"  # fmt: skip
        last = r.get("selections", {}).get("last", {}).get("success_rate", r["success_rate"])
        curve = " ".join(f"{h['step'] // 1000}k: {h['success_rate']:.2f}" for h in r["history"])
        rows.append(f"| {f.parent.name} | {shown} | {r['success_rate']:.2f} / {last:.2f} | {curve} | "
                    f"{r['env_steps_per_s']:.0f} | {r['train_seconds']:.0f} s |")  # fmt: skip
    return "\n".join(rows)


def demo_sweep_table(folder: Path, replay: Path, reps: dict[str, str] = REPS) -> str:
    """A demonstration sweep's runs (``folder/REP-tpv-TRAJ-s0/imitate.json``) by demonstration, beside each
    demonstration's blind replay (``replay``, scripts/replay_demonstrations.py): the success of the policy
    the true success selects, the last one and the one the learned return selects, and their means over
    the demonstrations that ran (MW_TOT_SWEEP_TABLE)."""
    blind = json.loads(replay.read_text())["success"]
    if not list(folder.glob("*-tpv-*/imitate.json")):
        return "(no run has finished yet)"
    names = sorted({f.parent.name.split("-tpv-")[0] for f in folder.glob("*-tpv-*/imitate.json")},
                   key=list(reps).index)  # fmt: skip
    head = "| demonstration | blind replay | " + " | ".join(f"{reps[n]} (best / last / learned return)"
                                                       for n in names)  # fmt: skip
    rows = [head + " |", "|---" * (2 + len(names)) + "|"]
    picked: dict[str, list[tuple[float, float, float]]] = {n: [] for n in names}
    for traj, b in blind.items():
        cells = []
        for n in names:
            f = folder / f"{n}-tpv-{traj}-s0" / "imitate.json"
            if not f.exists():
                cells.append("(not run)")
                continue
            r = json.loads(f.read_text())
            sel = r.get("selections", {})
            got = tuple(sel.get(k, {}).get("success_rate", r["success_rate"])
                        for k in ("best", "last", "learned-return"))  # fmt: skip
            picked[n].append(got)  # type: ignore[arg-type]
            cells.append(" / ".join(f"{x:.2f}" for x in got))
        rows.append(f"| {traj} | {b:.2f} | " + " | ".join(cells) + " |")
    means = []
    for n in names:
        runs = picked[n]
        avg = [sum(col) / len(runs) for col in zip(*runs, strict=True)] if runs else []
        means.append(" / ".join(f"**{x:.2f}**" for x in avg) + f" ({len(runs)} of {len(blind)})")
    rows.append(f"| mean | **{sum(blind.values()) / len(blind):.2f}** | " + " | ".join(means) + " |")
    return "\n".join(rows)


def ot_pace_table(path: Path) -> str:
    """scripts/ot_pace.py's output: each scripted behaviour's success and what ot and temporal-ot pay it
    under each pace (MW_OT_PACE_TABLE)."""
    r = json.loads(path.read_text())
    cols = [c for c in r["rows"][0] if c not in ("behaviour", "success")]
    rows = ["| behaviour | success | " + " | ".join(cols) + " |", "|---" * (2 + len(cols)) + "|"]
    for row in r["rows"]:
        rows.append(f"| {row['behaviour']} | {row['success']:.2f} | "
                    + " | ".join(f"{row[c]:.1f}" for c in cols) + " |")  # fmt: skip
    return "\n".join(rows)


def main(argv: list[str]) -> int:
    path = ROOT / "BENCHMARKS.md"
    text = path.read_text()
    fills = {"REWARD_TABLE": reward_table(), "BW_REWARD_TABLE": reward_table("blockworld")}
    fills["ISSUE40_TABLE"] = recipes_table([str(ROOT / "results" / d) for d in ISSUE40])
    flags = ROOT / "results" / "exploit_flags.json"
    if flags.exists():
        fills["EXPLOIT_TABLE"] = exploit_table(json.loads(flags.read_text())["runs"])
    fills |= representation_tables()
    fills["BW_LADDER2_TABLE"] = runs_table(ROOT / "results" / "blockworld" / "ladder2")
    fills["BW_LADDER3_TABLE"] = runs_table(ROOT / "results" / "blockworld" / "ladder3")
    fills["DEMO_SPREAD_TABLE"] = runs_table(ROOT / "results" / "demo-spread", "seed-*/imitate.json")
    for marker, task in (
        ("MW_LADDER_TABLE", "drawer-open-v3"),
        ("MW_BUTTON_LADDER_TABLE", "button-press-topdown-v3"),
    ):
        fills[marker] = runs_table(
            ROOT / "results" / "metaworld" / task / "ladder", settings=LEARNER_SETTINGS
        )
    mw = ROOT / "results" / "metaworld" / "drawer-open-v3"
    fills["MW_TOT_SWEEP_TABLE"] = demo_sweep_table(mw / "imitate-ppo-ar3-fs4-tot", mw / "replay.json")
    fills["MW_TOT_HOLD_TABLE"] = demo_sweep_table(mw / "imitate-ppo-ar3-fs4-tot-hold", mw / "replay.json")
    fills["MW_OT_PACE_TABLE"] = ot_pace_table(mw / "ot-pace" / "ours-traj_0004.json")
    button = ROOT / "results" / "metaworld" / "button-press-topdown-v3"
    fills["MW_OT_PACE_BUTTON_TABLE"] = ot_pace_table(button / "ot-pace" / "ours-traj_0004.json")
    fills["MW_BUTTON_TOT_TABLE"] = demo_sweep_table(
        button / "imitate-ppo-ar3-fs4-tot", button / "replay.json"
    )
    for marker, name in (
        ("LADDER_TABLE", "tableladder.json"),
        ("TABLE3_TABLE", "table3.json"),
        ("BW_LADDER_TABLE", "blockworld/tableladder.json"),
        ("BW_TABLE3_TABLE", "blockworld/table3.json"),
        ("BW_TABLE3_1E5_TABLE", "blockworld/t3-1e5/table3.json"),  # the default reward, 1e5 PPO steps
        ("FIG5_TABLE", "fig5-progress.json"),  # superseded: the progress reward of its time
        ("FIG5_DEFAULT_TABLE", "fig5.json"),
    ):
        f = ROOT / "results" / name
        if f.exists() and {"rows", "points"} & set(json.loads(f.read_text())):
            fills[marker] = format_imitation_table(json.loads(f.read_text()))
    for marker, table in fills.items():
        pattern = re.compile(rf"(<!-- {marker} -->\n).*?(\n<!-- /{marker} -->)", re.S)
        if not pattern.search(text):
            if marker.startswith(("BW_", "MW_", "FIG5", "TABLE1", "TABLE2")):  # these come when their runs do
                continue
            sys.exit(f"BENCHMARKS.md: marker {marker} not found")
        text = pattern.sub(lambda m, t=table: m.group(1) + t + m.group(2), text)
    if "--check" in argv:
        if text != path.read_text():
            print("BENCHMARKS.md's tables are stale: run python scripts/fill_benchmarks.py", file=sys.stderr)
            return 1
        return 0
    path.write_text(text)
    print("filled", ", ".join(fills))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
