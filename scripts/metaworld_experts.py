"""The scripted expert of each Meta-World task through tpil's adapter: success rate over seeds and steps to
the first success, within tpil's episode (150 steps). Physics only (``observation="state"``, no rendering).

    python scripts/metaworld_experts.py [--tasks reach-v3 ...|all] [--seeds 50] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from tpil.envs import make_expert, resolve

DEFAULT = ["reach-v3", "button-press-topdown-v3", "drawer-open-v3", "pick-place-v3"]


def measure(task: str, seeds: int) -> dict[str, object]:
    env = gym.make(resolve(f"metaworld/{task}"), image_size=16, observation="state").unwrapped
    expert = make_expert(env)
    first: list[int | None] = []
    t0 = time.perf_counter()
    for seed in range(seeds):
        env.reset(seed=seed)
        expert.reset()
        hit = None
        for t in range(env.max_steps):
            _, _, term, trunc, info = env.step(expert.act())
            if info["is_success"]:
                hit = t + 1
                break
            if term or trunc:
                break
        first.append(hit)
    env.close()
    steps = [s for s in first if s is not None]
    return {"task": task, "seeds": seeds, "success_rate": len(steps) / seeds,
            "steps_to_success": {"median": float(np.median(steps)) if steps else None,
                                 "max": max(steps) if steps else None},
            "failed_seeds": [i for i, s in enumerate(first) if s is None],
            "seconds": time.perf_counter() - t0}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="+", default=DEFAULT)
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--out", default="results/metaworld_experts.json")
    a = ap.parse_args()
    if a.tasks == ["all"]:
        from tpil.envs.metaworld import tasks

        a.tasks = tasks()
    rows = []
    for task in a.tasks:
        row = measure(task, a.seeds)
        rows.append(row)
        steps, took = row["steps_to_success"], row["seconds"]
        print(f"{task:32s} {row['success_rate']:.2f}  steps {steps}  {took:.0f} s")
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(rows, indent=2))  # after every task: a killed run keeps its rows


if __name__ == "__main__":
    main()
