"""What a representation's first-person code says about where a Meta-World task's object is: probes fit on
the train trajectories' expert frames and scored (R^2) on the test ones, from each run's FPV ``h`` to the
object's position and to its offset from the hand (x and y; the first object of Meta-World's own
observation, entries 4-6, the hand 0-2). A policy on ``h+proprio`` knows the hand; what it must read
from ``h`` is the offset.

    python scripts/metaworld_probe.py --data data/metaworld/drawer-open-v3.h5 RUN [RUN ...] [--out FILE.json]

Linear: scikit-learn's ``RidgeCV``; MLP: a 64-64 ``MLPRegressor`` (seed 0). Encoding and fitting take
about a minute on 2 cores.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from sklearn.linear_model import RidgeCV
from sklearn.neural_network import MLPRegressor

from tpil.data.dataset import open_dataset
from tpil.rl.demo import Encoders

TARGETS = ("object x", "object y", "object - hand x", "object - hand y")


def codes_and_targets(run: str, data: str, split: str) -> tuple[np.ndarray, np.ndarray]:
    """The run's FPV codes of every frame of ``split`` and the four targets of :data:`TARGETS`."""
    enc = Encoders(run, "cpu")
    h, y = [], []
    with open_dataset(data) as ds:
        for name in ds.split_names(split):
            t = ds[name]
            obs = np.asarray(t.state("observation"))
            h.append(enc.fpv(np.asarray(t.fpv)))
            y.append(np.concatenate([obs[:, 4:6], obs[:, 4:6] - obs[:, 0:2]], axis=1))
    return np.concatenate(h), np.concatenate(y)


def r2(pred: np.ndarray, y: np.ndarray) -> list[float]:
    return (1 - ((pred - y) ** 2).sum(0) / ((y - y.mean(0)) ** 2).sum(0)).round(3).tolist()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--data", required=True)
    ap.add_argument("--out")
    args = ap.parse_args()
    result: dict[str, dict[str, list[float]]] = {}
    for run in args.runs:
        (xtr, ytr), (xte, yte) = (codes_and_targets(run, args.data, s) for s in ("train", "test"))
        probes = {
            "linear": RidgeCV(),
            "mlp": MLPRegressor(hidden_layer_sizes=(64, 64), max_iter=500, random_state=0),
        }
        result[run] = {k: r2(p.fit(xtr, ytr).predict(xte), yte) for k, p in probes.items()}
        for k, v in result[run].items():
            print(f"{run}  {k:6s}  " + "  ".join(f"{t} {x:.2f}" for t, x in zip(TARGETS, v, strict=True)))
    if args.out:
        Path(args.out).write_text(json.dumps({"data": args.data, "targets": TARGETS, "r2": result}, indent=1))


if __name__ == "__main__":
    main()
