"""torchrun on CPU: 2 processes (gloo) take the steps 1 process takes; a run resumes with another count."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from cli_harness import assert_refused, cli

ARGS = ["--steps", "20", "--k", "4", "--xi", "2", "--groups", "2", "--h-groups", "2", "--h-views", "2",
        "--width", "4", "--eval-every", "10", "--ckpt-every", "10", "--threads", "1", "--quiet",
        "--precision", "fp32"]  # fmt: skip
# fp32: the split batches' sums agree to float rounding; bf16 autocast (auto on a bf16 CPU) rounds each
# half's activations on its own, 2e-3 apart after 20 steps


def tpil(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tpil.cli", *args], capture_output=True, text=True, timeout=600
    )


def train(data: Path, out: Path, *extra: str) -> dict:  # type: ignore[type-arg]
    r = tpil("train", "--data", str(data), "--out", str(out), *ARGS, *extra)
    assert r.returncode == 0, r.stderr[-3000:]
    return dict(json.loads((out / "train_summary.json").read_text()))


def test_two_processes_take_the_steps_of_one(tiny_dataset: Path, tmp_path: Path) -> None:
    one = train(tiny_dataset, tmp_path / "one")
    two = train(tiny_dataset, tmp_path / "two", "--nproc", "2")
    # the same global batch and permutations; gradients averaged over the 2 halves: float rounding only
    assert two["loss_history"] == pytest.approx(one["loss_history"], rel=1e-4)
    assert two["alignment_error"] == pytest.approx(one["alignment_error"], abs=1e-6)
    assert not (tmp_path / "two" / "tb" / "rank1").exists()  # rank 0 alone writes


@pytest.mark.slow
def test_torchrun_then_resume_with_one_process_takes_the_steps_of_one(tiny_dataset: Path, tmp_path: Path
                                                                      ) -> None:  # fmt: skip
    """torchrun -m tpil.train for 10 steps with 2 processes, resumed to 20 with 1: the 1-process losses."""
    one = train(tiny_dataset, tmp_path / "one")
    half = tmp_path / "half"
    torchrun = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node=2"]
    cmd = [*torchrun, "-m", "tpil.train", "--data", str(tiny_dataset), "--out", str(half), "--steps", "10",
           *ARGS[2:]]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    resumed = train(tiny_dataset, half, "--resume")
    assert resumed["loss_history"] == pytest.approx(one["loss_history"], rel=1e-4)


def test_bad_process_counts(tiny_dataset: Path, tmp_path: Path) -> None:
    for extra, needle in (
        (["--nproc", "0"], "--nproc"),
        (["--groups", "3", "--nproc", "2"], "multiples of 2"),
    ):
        assert_refused(cli("train", "--data", tiny_dataset, "--out", tmp_path / "x", *ARGS, *extra), needle)
        assert not (tmp_path / "x").exists()
