"""PPO environment steps/s with the learned reward on this machine: FPV rendering, batched encoding,
physics and PPO updates all counted. Compares SubprocVecEnv and DummyVecEnv in the same run.

    python bench/imitate.py RUN_DIR [--steps 8192] [--out bench/imitate.json] [--variants "subproc x8"]

To compare two versions of the code on one machine, run each checkout in turn, alternately, on the same
run: ``PYTHONPATH=CHECKOUT/src python bench/imitate.py RUN --steps 4096 --variants "subproc x8"``.

RUN_DIR is a trained representation (``tpil train``); without one, a 1-step model is trained on a small
collected dataset first (the speed does not depend on the weights).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
from pathlib import Path

from tpil.rl.config import ImitateConfig
from tpil.rl.imitate import imitate


def ensure_run(run: str | None, tmp: str) -> str:
    if run:
        return run
    from tpil.data.collect import CollectConfig, collect
    from tpil.train import TrainConfig, train

    data = f"{tmp}/bench.h5"
    collect(CollectConfig(trajectories=5, views=2, size=64, out=data), progress=False)
    train(TrainConfig(data=data, out=f"{tmp}/rep", steps=1, h_views=2), progress=False)
    return f"{tmp}/rep"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", nargs="?", default=None)
    ap.add_argument("--steps", type=int, default=8192)
    ap.add_argument("--out", default="bench/imitate.json")
    ap.add_argument("--variants", default="subproc x8,subproc x4,dummy x8", help="comma-separated")
    a = ap.parse_args()
    variants = [v.strip() for v in a.variants.split(",")]
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        run = ensure_run(a.run, tmp)
        for name in variants:
            vec, _, n_envs = name.partition(" x")
            n = int(n_envs)
            cfg = ImitateConfig(
                check_episodes=0,
                run=run,
                steps=a.steps,
                n_envs=n,
                vec=vec,
                eval_every=10**9,
                eval_episodes=1,
                final_episodes=1,
                out=f"{tmp}/imit-{vec}-{n}",
            )
            r = imitate(cfg, progress=False)
            rows[name] = r["env_steps_per_s"]
    base = rows.get("dummy x8")
    print(f"{'vec env':<14}{'steps/s':>9}{'vs dummy x8':>13}")
    for name, sps in rows.items():
        print(f"{name:<14}{sps:>9.0f}" + (f"{sps / base:>12.2f}x" if base else ""))
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    Path(a.out).write_text(json.dumps({"machine": machine, "steps": a.steps, "steps_per_s": rows}, indent=2))


if __name__ == "__main__":
    main()
