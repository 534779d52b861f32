"""The "new cameras" table of BENCHMARKS.md: representations trained on the fixed rig (Table I's runs,
read from results/table1.json) and on the random rig (results/cameras/SLUG-sSEED, trained by
`tpil train --data data/panda-random.h5 ...`), measured on the training rig's test split
(data/panda.h5), on their own rig's test split, and on the unseen rig (data/panda-unseen.h5, all 10
trajectories). Evaluations missing from a run folder are made here (`tpil evaluate`'s function).

usage: python scripts/cameras_table.py [--results results] [--json results/cameras.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from tpil.evaluate import evaluate_run, result_path

ADV = "camera jitter + adversarial camera classifier (--shift 4 --camera-adv 1)"
ROWS = [  # (model, training rig, addition, Table I row or run slug)
    ("multi-view TCN", "fixed", "", "multi-view TCN"),
    ("ours 0-d v", "fixed", "", "ours 0-d v"),
    ("ours 8-d v", "fixed", "", "ours 8-d v"),
    ("multi-view TCN", "random", "", "multiview_TCN-random"),
    ("ours 0-d v", "random", "", "ours_0d_v-random"),
    ("ours 8-d v", "random", "", "ours_8d_v-random"),
    ("multi-view TCN", "random", "camera jitter (--shift 4)", "multiview_TCN-random-shift4"),
    ("ours 8-d v", "random", "camera jitter (--shift 4)", "ours_8d_v-random-shift4"),
    ("ours 8-d v", "random", "8 views per L_permute group (--h-views 8)", "ours_8d_v-random-hviews8"),
    ("ours 8-d v", "random", "colour jitter per view (--color 0.3)", "ours_8d_v-random-color3"),
    ("ours 8-d v", "random", "camera penalty on h (--view-match 1)", "ours_8d_v-random-vmatch1"),
    ("multi-view TCN", "random", ADV, "multiview_TCN-random-shift4-adv1"),
    ("ours 8-d v", "random", ADV, "ours_8d_v-random-shift4-adv1"),
]
SEEDS = (0, 1, 2)
TRAIN_RIG, UNSEEN = "data/panda.h5", "data/panda-unseen.h5"


def _eval(run: Path, data: str | None, split: str) -> dict:
    path = result_path(run, data, split)
    if path.exists():
        result = json.loads(path.read_text())
        if "probes" in result:
            return result
    return evaluate_run(run, data=data, split=split, probes=True)


def random_rig_row(results: Path, slug: str) -> dict | None:
    per: dict[str, list[float]] = {"rig": [], "own": [], "unseen": [], "h_cam": [], "spread": [], "seeds": []}
    for seed in SEEDS:
        run = results / "cameras" / f"{slug}-s{seed}"
        if not (run / "train_summary.json").exists():
            continue
        rig, own, unseen = _eval(run, TRAIN_RIG, "test"), _eval(run, None, "test"), _eval(run, UNSEEN, "all")
        per["seeds"].append(seed)
        per["rig"].append(rig["alignment_error"])
        per["own"].append(own["alignment_error"])
        per["unseen"].append(unseen["alignment_error"])
        per["h_cam"].append(unseen["probes"]["h_to_camera_accuracy"])
        per["spread"].append(float(np.std(list(unseen["per_view_alignment_error"].values()))))
    return per if per["seeds"] else None


def fixed_rig_row(table1: dict, name: str) -> dict | None:
    row = next((r for r in table1["rows"] if r["row"] == name), None)
    if row is None:
        return None
    seeds = [int(s) for s in row["seed_results"]]
    recs = [row["seed_results"][str(s)] for s in seeds]
    rig = [r["alignment_error"] for r in recs]
    return {"seeds": seeds, "rig": rig, "own": rig, "unseen": [r["unseen_alignment_error"] for r in recs],
            "h_cam": [r["unseen_probes"]["h_to_camera_accuracy"] for r in recs], "spread": []}  # fmt: skip


def _cell(values: list[float], digits: int = 4) -> str:
    if not values:
        return "-"
    return (
        f"{np.mean(values):.{digits}f} +- {np.std(values):.{digits}f}"
        if len(values) > 1
        else f"{values[0]:.{digits}f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--results", default="results")
    ap.add_argument("--json", default="results/cameras.json")
    args = ap.parse_args()
    results = Path(args.results)
    table1 = json.loads((results / "table1.json").read_text())
    out = []
    for model, rig, addition, key in ROWS:
        per = fixed_rig_row(table1, key) if rig == "fixed" else random_rig_row(results, key)
        if per is None:
            continue
        out.append({"model": model, "training_rig": rig, "addition": addition, **per})
    Path(args.json).write_text(json.dumps({"rows": out, "seeds": list(SEEDS)}, indent=1))
    tcn = {(r["training_rig"], r["addition"]): r for r in out if r["model"] == "multi-view TCN"}
    head = ["model", "training rig", "addition", "seeds", "training rig's test split (data/panda.h5)",
            "own rig's test split", "unseen rig", "unseen / own rig", "ours / TCN, unseen",
            "ours / TCN, own rig", "h -> camera, unseen (chance 0.11)",
            "per-view spread, unseen"]  # fmt: skip
    print("| " + " | ".join(head) + " |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in out:
        ratio = np.mean(r["unseen"]) / np.mean(r["own"])
        # against TCN trained the same way (rig and addition), else on the same rig with the same --shift
        shifted = "camera jitter (--shift 4)" if "--shift 4" in r["addition"] else ""
        base = tcn.get((r["training_rig"], r["addition"]), tcn.get((r["training_rig"], shifted)))
        other = base is not None and base is not r
        vs_unseen = f"{np.mean(r['unseen']) / np.mean(base['unseen']):.2f}" if other else "-"  # type: ignore[index]
        vs_rig = f"{np.mean(r['own']) / np.mean(base['own']):.2f}" if other else "-"  # type: ignore[index]
        cells = [r["model"], r["training_rig"], r["addition"] or "-", str(len(r["seeds"])), _cell(r["rig"]),
                 _cell(r["own"]), _cell(r["unseen"]), f"{ratio:.2f}x", vs_unseen, vs_rig,
                 _cell(r["h_cam"], 3), _cell(r["spread"], 3)]  # fmt: skip
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
