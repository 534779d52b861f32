"""In-memory against streamed training on a dataset of 10 times the paper's size: images/s through the
full training step and the peak resident memory of each, measured in the same run, each in its own process.

    python bench/stream.py [--source data/panda.h5] [--copies 10] [--steps 40] [--out bench/stream.json]

The large dataset is made by copying the source's trajectories ``copies`` times under new names (the I/O
and memory do not depend on the frames' content); it is written next to the output and removed after.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py


def _copy(src: h5py.Group, dst: h5py.Group, name: str, chunk: int, compression: str) -> None:
    """One trajectory, re-chunked to ``chunk`` frames per chunk (0: as in the source)."""
    if not chunk:
        src.file.copy(src, dst, name=name)
        return
    g = dst.create_group(name)
    for k, v in src.attrs.items():
        g.attrs[k] = v
    for key in src:
        if key in ("fpv", "tpv"):
            a = src[key][:]
            chunks = (
                (min(chunk, a.shape[0]), *a.shape[1:])
                if key == "fpv"
                else (1, min(chunk, a.shape[1]), *a.shape[2:])
            )
            g.create_dataset(
                key, data=a, chunks=chunks, compression=None if compression == "none" else compression
            )
        else:
            src.file.copy(src[key], g, name=key)


def make_big(source: str, copies: int, out: Path, chunk: int = 0, compression: str = "lzf") -> int:
    with h5py.File(source, "r") as src, h5py.File(out, "w") as dst:
        for k, v in src.attrs.items():
            dst.attrs[k] = v
        g = dst.create_group("trajectories")
        n = 0
        for c in range(copies):
            for name in sorted(src["trajectories"]):
                if c and src["trajectories"][name].attrs["split"] == "test":
                    continue  # one copy of the test split: the benchmark is about the train split
                _copy(src["trajectories"][name], g, f"c{c:02d}_{name}", chunk, compression)
                n += 1
        dst.attrs["num_trajectories"] = n
    return n


def run_mode(data: Path, mode: str, steps: int, tmp: str) -> dict[str, float]:
    code = f"""
import json, resource, time
from tpil.train import TrainConfig, train
t0 = time.perf_counter()
cfg = TrainConfig(data={str(data)!r}, out={tmp + "/run-" + mode!r}, steps={steps}, eval_every={steps},
                  ckpt_every={steps}, stream={mode!r}, threads=0)
r = train(cfg, progress=False)
from tpil.viz.representation import read_scalars
speed = read_scalars({tmp + "/run-" + mode!r} + "/tb")["speed/images_per_s"][-1][1]  # training steps only
print(json.dumps({{"images_per_s": speed, "wall_s": time.perf_counter() - t0,
                  "peak_rss_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20}}))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", default="data/panda.h5")
    ap.add_argument("--copies", type=int, default=10)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--out", default="bench/stream.json")
    ap.add_argument(
        "--chunk-frames", type=int, default=0, help="re-chunk the copies (0: the source's chunks)"
    )
    ap.add_argument("--compression", default="lzf", help="with --chunk-frames: lzf | gzip | none")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(dir=Path(a.out).parent) as tmp:
        big = Path(tmp) / "big.h5"
        t0 = time.perf_counter()
        n = make_big(a.source, a.copies, big, a.chunk_frames, a.compression)
        mib = big.stat().st_size / 2**20
        layout = (
            f"chunks of {a.chunk_frames} frames, {a.compression}" if a.chunk_frames else "the source's chunks"
        )
        print(f"{n} trajectories, {mib:.0f} MiB on disk, {layout} ({time.perf_counter() - t0:.0f} s)")
        rows = {mode: run_mode(big, mode, a.steps, tmp) for mode in ("off", "on")}
    base = rows["off"]["images_per_s"]
    print(f"{'train split':<12}{'images/s':>10}{'vs memory':>11}{'peak RSS GB':>13}{'wall s':>8}")
    for mode, r in rows.items():
        name = "in memory" if mode == "off" else "streamed"
        ips = r["images_per_s"]
        print(f"{name:<12}{ips:>10.0f}{ips / base:>10.2f}x{r['peak_rss_gb']:>13.2f}{r['wall_s']:>8.0f}")
    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"
    Path(a.out).write_text(json.dumps({"machine": machine, "trajectories": n, "steps": a.steps, "rows": rows},
                                      indent=2))  # fmt: skip


if __name__ == "__main__":
    main()
