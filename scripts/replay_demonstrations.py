"""How far copying a demonstration blindly goes: each demonstration's recorded actions replayed open loop
(no observation) on new object positions, and the share of episodes that succeed. A policy that
reproduces the demonstration's motion without looking reaches about this; one that perceives where the
object is can do better. Physics only (``observation="state"``, no rendering).

    python scripts/replay_demonstrations.py --data data/metaworld/drawer-open-v3.h5 [--demos 5]
        [--seeds 30] [--out FILE.json]

The demonstrations are the dataset's first ``--demos`` test trajectories (those ``tpil imitate`` and
``tpil reproduce --table demos`` use); the episodes use seeds 10000, 10001, ... (the datasets use 0..29),
the env's own episode length, the actions then zeros to its end.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from tpil.data.dataset import open_dataset
from tpil.envs import make


def replay(env_id: str, actions: np.ndarray, seeds: range) -> float:
    """Share of ``seeds`` whose episode succeeds at some step while ``actions`` are replayed."""
    env = make(env_id, observation="state").unwrapped
    wins = 0
    try:
        for seed in seeds:
            env.reset(seed=seed)
            for t in range(env.max_steps):
                a = actions[t] if t < len(actions) else np.zeros_like(actions[0])
                _, _, term, trunc, info = env.step(a)
                if info["is_success"]:
                    wins += 1
                    break
                if term or trunc:
                    break
    finally:
        env.close()
    return wins / len(seeds)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--demos", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=30)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    ds = open_dataset(args.data)
    t0 = time.perf_counter()
    rows = {}
    for name in ds.split_names("test")[: args.demos]:
        actions = np.asarray(ds[name].actions, dtype=np.float32)
        rows[name] = replay(ds.env_id, actions, range(10_000, 10_000 + args.seeds))
        print(f"{name}: {rows[name]:.2f} of {args.seeds} new positions", flush=True)
    mean = float(np.mean(list(rows.values())))
    print(f"mean {mean:.2f}")
    if args.out:
        result = {"data": args.data, "env_id": ds.env_id, "seeds": args.seeds, "success": rows, "mean": mean,
                  "wall_seconds": time.perf_counter() - t0}  # fmt: skip
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
