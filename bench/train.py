"""Training throughput of the dual auto-encoder on the CPU: images/s through the model (forward +
backward + Adam step) and the share of the machine's measured matmul rate that the step reaches.

Variants measured in the same run: fp32, fp32 + channels-last, bf16 autocast, bf16 autocast +
channels-last. FLOPs per step come from torch's FlopCounterMode, the peak from a timed 1024^3 matmul.

Then how ``tpil train`` scales with processes, in the same run, on a small collected dataset: 1 process
with 1 thread, 1 process with 2 threads, and 2 torchrun ranks (``--nproc 2``) with 1 thread each, the same
global batch and steps; steps/s from each run's own ``train_seconds``, as ratios to the first.

    python bench/train.py [--size 64] [--batch 128] [--iters 12] [--rank-steps 60] [--out bench/train.json]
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
from contextlib import nullcontext
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

from tpil import losses
from tpil.models import DualAutoEncoder


def matmul_rate(dtype: torch.dtype, n: int = 1024, seconds: float = 1.0) -> float:
    """FLOP/s of an n^3 matmul, repeated until ``seconds`` have passed (bf16 without native support can be
    ~40x slower than fp32: a fixed repeat count would take minutes there)."""
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    torch.mm(a, b)
    reps, t0 = 0, time.perf_counter()
    while reps == 0 or time.perf_counter() - t0 < seconds:
        torch.mm(a, b)
        reps += 1
    return 2 * n**3 * reps / (time.perf_counter() - t0)


def step_fn(model: DualAutoEncoder, opt: torch.optim.Optimizer, x: torch.Tensor, bf16: bool) -> None:
    ctx = torch.autocast("cpu", dtype=torch.bfloat16) if bf16 else nullcontext()
    with ctx:
        out = model(x, "tpv")
        loss = losses.reconstruction(out.recon.float(), x) + out.h.float().pow(2).mean()
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()


def measure(size: int, batch: int, iters: int, bf16: bool, channels_last: bool) -> dict[str, float]:
    torch.manual_seed(0)
    model = DualAutoEncoder(size, 16, 8)
    x = torch.rand(batch, 3, size, size)
    if channels_last:
        model = model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        x = x.contiguous(memory_format=torch.channels_last)
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    for _ in range(2):
        step_fn(model, opt, x, bf16)
    with FlopCounterMode(display=False) as fc:
        step_fn(model, opt, x, bf16)
    flops = fc.get_total_flops()
    times = []
    for _ in range(iters):
        t0 = time.perf_counter()
        step_fn(model, opt, x, bf16)
        times.append(time.perf_counter() - t0)
    times.sort()
    median = times[len(times) // 2]
    return {"images_per_s": batch / median, "flops_per_step": flops, "flop_rate": flops / median}


def rank_scaling(steps: int) -> dict[str, dict[str, float]]:
    """steps/s of ``tpil train`` with 1 process x 1 thread, 1 x 2 and 2 ranks x 1 (gloo, this machine)."""
    tpil = [sys.executable, "-c", "import sys; from tpil.cli import main; sys.exit(main())"]
    out: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory() as d:
        data = f"{d}/d.h5"
        subprocess.run([*tpil, "collect", "panda", "--trajectories", "6", "--views", "3", "--size", "64",
                        "--out", data, "--seed", "0"], check=True, capture_output=True)  # fmt: skip
        for name, nproc, threads in (("1 process, 1 thread", 1, 1), ("1 process, 2 threads", 1, 2),
                                     ("2 ranks, 1 thread each", 2, 1)):  # fmt: skip
            run = f"{d}/run-{nproc}-{threads}"
            cmd = [*tpil, "train", "--data", data, "--out", run, "--steps", str(steps), "--eval-every",
                   str(steps), "--threads", str(threads), "--nproc", str(nproc)]  # fmt: skip
            subprocess.run(cmd, check=True, capture_output=True)
            seconds = json.loads(Path(run, "train_summary.json").read_text())["train_seconds"]
            out[name] = {"steps": steps, "seconds": seconds, "steps_per_s": steps / seconds}
    base = out["1 process, 1 thread"]["steps_per_s"]
    for r in out.values():
        r["vs_1_process_1_thread"] = r["steps_per_s"] / base
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--iters", type=int, default=12)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--rank-steps", type=int, default=60, help="steps of each tpil train run (0: skip)")
    ap.add_argument("--out", default="bench/train.json")
    a = ap.parse_args()
    torch.set_num_threads(a.threads or os.cpu_count() or 1)
    fp32_peak = matmul_rate(torch.float32)
    bf16_peak = matmul_rate(torch.bfloat16)
    rows = {}
    for name, bf16, cl in (
        ("fp32", False, False),
        ("fp32 + channels-last", False, True),
        ("bf16 autocast", True, False),
        ("bf16 autocast + channels-last", True, True),
    ):
        rows[name] = measure(a.size, a.batch, a.iters, bf16, cl)
    base = rows["fp32"]["images_per_s"]
    print(f"matmul peak: fp32 {fp32_peak / 1e9:.0f} GFLOP/s, bf16 {bf16_peak / 1e9:.0f} GFLOP/s")
    print(f"MFLOP per image (fwd + bwd): {rows['fp32']['flops_per_step'] / a.batch / 1e6:.0f}")
    print(f"{'variant':<32}{'images/s':>10}{'vs fp32':>9}{'% fp32 peak':>13}")
    for name, r in rows.items():
        share = 100 * r["flop_rate"] / fp32_peak
        print(f"{name:<32}{r['images_per_s']:>10.0f}{r['images_per_s'] / base:>8.2f}x{share:>12.0f}%")
    scaling = rank_scaling(a.rank_steps) if a.rank_steps else {}
    if scaling:
        print(f"{'tpil train':<32}{'steps/s':>10}{'vs 1x1':>9}")
        for name, r in scaling.items():
            print(f"{name:<32}{r['steps_per_s']:>10.2f}{r['vs_1_process_1_thread']:>8.2f}x")
    result = {
        "rank_scaling": scaling,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "threads": torch.get_num_threads(),
        "size": a.size,
        "batch": a.batch,
        "matmul_fp32_flops": fp32_peak,
        "matmul_bf16_flops": bf16_peak,
        "variants": rows,
    }
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
