"""Training on several processes or machines with ``torch.distributed`` (``torchrun``): gloo on CPUs,
nccl on GPUs.

Every rank draws the same global batch (one sampler, one seed), trains on its own slice of the groups
(:meth:`~tpil.data.samplers.Batch.shard`) and averages the gradients with the others before the optimiser
step, so N ranks take the steps one process would (to float rounding; tested with 2 CPU processes). The
gradients are all-reduced here rather than through the ``DistributedDataParallel`` wrapper because the
objectives call the models' ``encode`` and ``decode`` methods, not ``forward``, which DDP's hooks require.
Rank 0 alone writes checkpoints, logs and evaluations; checkpoints hold the global sampler state, so a run
resumes with any number of ranks.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from datetime import timedelta

import torch
from torch import nn


def timeout() -> timedelta:
    """How long a collective waits for the other ranks (``TPIL_DIST_TIMEOUT`` seconds, default 300) before
    it fails: a rank that died on another machine ends the others in bounded time (torchrun stops the
    ranks of its own machine at once)."""
    return timedelta(seconds=float(os.environ.get("TPIL_DIST_TIMEOUT", "300")))


@dataclass(frozen=True)
class World:
    rank: int = 0
    size: int = 1

    @property
    def main(self) -> bool:
        return self.rank == 0

    @classmethod
    def from_env(cls, device: torch.device) -> World:
        """The torchrun world (``WORLD_SIZE``, ``RANK``), its process group started; one process without."""
        size = int(os.environ.get("WORLD_SIZE", "1"))
        if size <= 1:
            return cls()
        import torch.distributed as dist

        if not dist.is_initialized():  # a collective waits at most TIMEOUT for a rank that died elsewhere
            dist.init_process_group("nccl" if device.type == "cuda" else "gloo", timeout=timeout())
        return cls(dist.get_rank(), dist.get_world_size())

    def average_gradients(self, model: nn.Module) -> None:
        """Mean of every parameter's gradient over the ranks (one flat all-reduce)."""
        if self.size == 1:
            return
        import torch.distributed as dist

        # the same objective on every rank: the same parameters have no gradient (None stays None, as Adam
        # then skips them exactly as one process would)
        params = [p for p in model.parameters() if p.grad is not None]
        flat = torch.cat([p.grad.reshape(-1) for p in params])  # type: ignore[union-attr]
        dist.all_reduce(flat)
        flat /= self.size
        offset = 0
        for p in params:
            n = p.numel()
            p.grad = flat[offset : offset + n].view_as(p).clone()
            offset += n

    def mean(self, metrics: dict[str, float]) -> dict[str, float]:
        """The ranks' mean of each metric (equal slices: the global batch's value)."""
        if self.size == 1:
            return metrics
        import torch.distributed as dist

        keys = sorted(metrics)
        t = torch.tensor([metrics[k] for k in keys], dtype=torch.float64)
        dist.all_reduce(t)
        return {k: float(v) / self.size for k, v in zip(keys, t.tolist(), strict=True)}

    def barrier(self) -> None:
        if self.size > 1:
            import torch.distributed as dist

            dist.barrier()

    def close(self) -> None:
        if self.size > 1:
            import torch.distributed as dist

            if dist.is_initialized():
                dist.destroy_process_group()
