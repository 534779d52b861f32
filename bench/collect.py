"""Collection throughput: frames/s of expert rollouts (FPV + every TPV counted), low-poly vs stock meshes.

Both rigs are measured in the same run and reported as a ratio; absolute numbers move with the machine's
load. Also measures the end-to-end ``collect()`` (worker processes + HDF5 writing) with the low-poly rig,
with 1 and with 2 worker processes in the same run: the ratio is how collection scales with workers.

    python bench/collect.py [--trajectories 8] [--stock-trajectories 2] [--out bench/collect.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

from tpil.data.collect import CollectConfig, collect, make_env, make_expert, rollout


def rollout_fps(
    env_id: str, low_poly: bool | None, trajectories: int, views: int, size: int
) -> dict[str, float]:
    env = make_env(env_id, size, {} if low_poly is None else {"low_poly": low_poly})
    expert = make_expert(env)
    rollout(env, expert, 10_000, views)  # warm-up
    frames = 0
    t0 = time.perf_counter()
    for i in range(trajectories):
        r = rollout(env, expert, i, views)
        frames += r["fpv"].shape[0] * (1 + r["tpv"].shape[0])
    dt = time.perf_counter() - t0
    env.close()
    return {"frames": frames, "seconds": dt, "frames_per_s": frames / dt}


def end_to_end(trajectories: int, views: int, size: int, workers: int) -> dict[str, float]:
    """``collect()`` as the CLI runs it (worker processes, HDF5 writing), timed from start to closed file."""
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        cfg = CollectConfig(
            trajectories=trajectories, views=views, size=size, out=f"{d}/b.h5", workers=workers
        )
        summary = collect(cfg, progress=False)
        dt = time.perf_counter() - t0
    return {"trajectories": summary["trajectories"], "frames": summary["frames_total"], "seconds": dt,
            "frames_per_s": summary["frames_total"] / dt, "workers": workers}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="tpil/PandaPick-v0")
    ap.add_argument("--trajectories", type=int, default=8)
    ap.add_argument("--stock-trajectories", type=int, default=2)
    ap.add_argument("--views", type=int, default=9)
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--out", default="bench/collect.json")
    a = ap.parse_args()

    low = rollout_fps(a.env, True, a.trajectories, a.views, a.size)
    stock = rollout_fps(a.env, False, a.stock_trajectories, a.views, a.size)
    block = rollout_fps("tpil/BlockWorldReach-v0", None, a.trajectories, 8, a.size)
    by_workers = {n: end_to_end(2 * a.trajectories, a.views, a.size, n) for n in (1, 2)}
    e2e = by_workers[2]
    result = {
        "env": a.env,
        "views": a.views,
        "size": a.size,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "rollout_low_poly": low,
        "rollout_stock": stock,
        "ratio_low_poly_over_stock": low["frames_per_s"] / stock["frames_per_s"],
        "collect_end_to_end_low_poly": e2e,
        "collect_end_to_end_1_worker": by_workers[1],
        "ratio_2_workers_over_1": by_workers[2]["frames_per_s"] / by_workers[1]["frames_per_s"],
        "rollout_blockworld": block,
    }
    print(f"{'rig':<34}{'frames':>8}{'seconds':>9}{'frames/s':>10}")
    for label, r in (
        ("low-poly, 1 process", low),
        ("stock meshes, 1 process", stock),
        ("low-poly, collect(), 1 worker", by_workers[1]),
        ("low-poly, collect(), 2 workers", e2e),
        ("block world (8 TPV), 1 process", block),
    ):
        print(f"{label:<34}{r['frames']:>8}{r['seconds']:>9.2f}{r['frames_per_s']:>10.0f}")
    print(f"ratio low-poly / stock (1 process each): {result['ratio_low_poly_over_stock']:.1f}x")
    print(f"ratio collect() 2 workers / 1 worker: {result['ratio_2_workers_over_1']:.2f}x")
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
