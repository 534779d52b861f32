"""Training throughput of the dual auto-encoder on the CPU: images/s through the model (forward +
backward + Adam step) and the share of the machine's measured matmul rate that the step reaches.

Variants measured in the same run: fp32, fp32 + channels-last, bf16 autocast, bf16 autocast +
channels-last. FLOPs per step come from torch's FlopCounterMode, the peak from a timed 2048^3 matmul.

    python bench/train.py [--size 64] [--batch 128] [--iters 12] [--out bench/train.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from contextlib import nullcontext
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

from tpil import losses
from tpil.models import DualAutoEncoder


def matmul_rate(dtype: torch.dtype, n: int = 2048, reps: int = 10) -> float:
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    torch.mm(a, b)
    t0 = time.perf_counter()
    for _ in range(reps):
        torch.mm(a, b)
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--iters", type=int, default=12)
    ap.add_argument("--threads", type=int, default=0)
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
    result = {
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
