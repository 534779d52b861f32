"""The off-path probe of representations, as BENCHMARKS.md's table: one row per run directory, read from
its evaluations (made first where missing).

    python scripts/offpath_table.py RUN [RUN ...] [--unseen data/panda-unseen.h5]

Per run: the dataset and how it was trained (off-path siblings, hard negatives), the test alignment, the
probe's decay, its ceiling, the false matches and the best cosine at 1 / 2 / 4 / 8 cm (``tpil evaluate RUN
--off-path``); with ``--unseen``, the camera probe and the camera's share of ``h`` on those cameras
(``tpil evaluate RUN --data UNSEEN --split all``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from tpil.evaluate import evaluate_run, result_path


def _eval(run: Path, data: str | None, split: str, off_path: bool) -> dict[str, Any]:
    path = result_path(run, data, split)
    if path.exists():
        res = json.loads(path.read_text())
        if not off_path or "off_path" in res:
            return res
    return evaluate_run(run, data=data, split=split, probes=not off_path, off_path=off_path)


def row(run: Path, unseen: str | None) -> str:
    cfg = json.loads((run / "config.json").read_text())
    train = cfg["train"]
    data = Path(cfg["data"]["path"]).name
    how = ", ".join(x for x in ("hard negatives" if train.get("hard_negatives") else "",) if x) or "-"
    res = _eval(run, None, "test", off_path=True)
    p = res["off_path"]
    cos = " / ".join(f"{v:.2f}" for v in p["best_cosine_by_displacement"].values())
    ceiling = "-" if p.get("decay_ceiling") is None else f"{p['decay_ceiling']:.3f}"
    cells = [run.name, data, how, f"{res['alignment_error']:.4f}", f"{p['decay_spearman']:.3f}", ceiling,
             "-" if p["false_match_rate"] is None else f"{p['false_match_rate']:.3f}", cos]  # fmt: skip
    if unseen:
        q = _eval(run, unseen, "all", off_path=False)["probes"]
        cells += [f"{q['h_to_camera_accuracy']:.3f}", f"{q['h_camera_share']:.3f}"]
    return "| " + " | ".join(cells) + " |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--unseen", default=None, help="a dataset of unseen cameras (all its trajectories)")
    a = ap.parse_args()
    head = ["representation", "data", "training", "test alignment", "decay (ideal -1)", "ceiling",
            "false matches (ideal 0)", "best cosine at 1 / 2 / 4 / 8 cm"]  # fmt: skip
    if a.unseen:
        head += ["h -> camera, unseen (chance 0.11)", "camera's share of h, unseen"]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for run in a.runs:
        print(row(run, a.unseen))


if __name__ == "__main__":
    main()
