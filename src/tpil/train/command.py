"""``tpil train`` as a command: the training config plus how the command runs (processes, resume,
overwrite, progress), and the torchrun relaunch for several processes on this machine."""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from tpil.cliconfig import add_config_args, config_from_args
from tpil.errors import TpilError
from tpil.errors import TpilError as Error
from tpil.evaluate import format_table
from tpil.train.config import TrainConfig, uses_h_groups
from tpil.train.trainer import train


@dataclass(frozen=True)
class TrainCommand(TrainConfig):
    """:param nproc: processes (torchrun on this machine).
    :param tc_only: L_tc alone (Table II): --no-recon --permute none.
    :param resume: continue the run in --out up to --steps.
    :param overwrite: replace an output written by tpil (never an input).
    :param quiet: no progress bar."""

    nproc: int = 1
    tc_only: bool = False
    resume: bool = False
    overwrite: bool = False
    quiet: bool = False

    def __post_init__(self) -> None:
        if self.tc_only:  # frozen: the preset's values are the ones the run records
            object.__setattr__(self, "recon", False)
            object.__setattr__(self, "permute", "none")
        if self.nproc < 1:
            raise TpilError(f"--nproc must be at least 1, got {self.nproc}")
        super().__post_init__()

    def train_config(self) -> TrainConfig:
        """The training's own config (what the run records), without the command's settings."""
        return TrainConfig(**{f.name: getattr(self, f.name) for f in fields(TrainConfig)})


NOISE = ("*****", "Setting OMP_NUM_THREADS")  # torchrun's banner, when OMP_NUM_THREADS is unset


def _torchrun(nproc: int, argv: list[str], out: str) -> None:
    """Run this same training under torchrun with ``nproc`` processes on this machine. The ranks' output
    passes through; when one fails, torchrun stops the others and its report becomes one line
    (:func:`_failure`), the full text kept in a log file."""
    i = argv.index("--nproc")
    argv = argv[:i] + argv[i + 2 :]
    argv = argv[1:] if argv[:1] == ["train"] else argv  # tpil train ARGS -> python -m tpil.train ARGS
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={nproc}",
           "-m", "tpil.train", *argv]  # fmt: skip
    env = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    with tempfile.NamedTemporaryFile("w+", prefix="tpil-torchrun-", suffix=".log", delete=False) as log:
        proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env=env)
        assert proc.stderr is not None
        quiet = False  # after the first traceback line: into the log only
        for line in proc.stderr:
            log.write(line)
            quiet = (
                quiet
                or "Traceback (most recent call last)" in line
                or "distributed/elastic" in line.replace(".", "/")
            )
            if not quiet and not line.startswith(NOISE):
                sys.stderr.write(line)
        code = proc.wait()
    if not code:
        os.unlink(log.name)
        return
    raise TpilError(_failure(Path(log.name), nproc, out))


def _failure(log: Path, nproc: int, out: str) -> str:
    """One line for a failed torchrun: a rank's own error line when it printed one, else which rank died
    of what, and how to continue."""
    text = log.read_text(errors="replace")
    own = re.findall(r"tpil train: error: (.*)", text)
    if own:
        return own[0]
    failed = re.compile(r"rank\s*:\s*(\d+).*?\n\s*exitcode\s*:\s*(-?\d+)")
    cause = failed.findall(text.split("Root Cause", 1)[-1]) or failed.findall(text)
    if cause:
        rank, code = int(cause[0][0]), int(cause[0][1])
        what = f"was killed by {signal.Signals(-code).name}" if code < 0 else f"exited with {code}"
    else:
        rank, what = -1, "failed"
    who = f"rank {rank} of {nproc}" if rank >= 0 else "a rank"
    try:
        step = json.loads((Path(out) / "trainer.json").read_text())["step"]
        where = f"{out} keeps its checkpoint of step {step}: continue with --resume"
    except (OSError, ValueError, KeyError, TypeError):
        where = f"{out} has no checkpoint yet: start again"
    return f"{who} {what}; torchrun stopped the others; {where} (torchrun's output: {log})"


def run_train(cmd: TrainCommand, argv: list[str] | None = None) -> dict[str, Any] | None:
    """``tpil train``; with ``nproc`` > 1 (and not already under torchrun) relaunches ``argv`` (default:
    this process's arguments) under torchrun."""
    cfg = cmd.train_config()
    if cmd.nproc > 1 and "WORLD_SIZE" not in os.environ:
        h_groups = cfg.h_groups if uses_h_groups(cfg) else 0
        if cfg.groups % cmd.nproc or h_groups % cmd.nproc:
            raise TpilError(f"--groups {cfg.groups} and --h-groups {h_groups} must be multiples of "
                            f"{cmd.nproc} (--nproc): each process trains an equal slice of the global "
                            "batch")  # fmt: skip
        _torchrun(cmd.nproc, list(sys.argv[1:] if argv is None else argv), cfg.out)
        return None
    result = train(cfg, resume=cmd.resume, overwrite=cmd.overwrite, progress=not cmd.quiet)
    if not result:  # a rank other than 0 of a distributed run: rank 0 reports
        return None
    print(format_table([(cfg.out, result)]))
    print(f"run saved in {cfg.out} ({result['train_seconds']:.0f} s)")
    return result


def main(argv: list[str] | None = None) -> int:
    """``python -m tpil.train ARGS`` (what torchrun runs): ``tpil train ARGS``."""

    ap = argparse.ArgumentParser(prog="tpil train")
    add_config_args(ap, TrainCommand)
    args = ap.parse_args(argv)
    try:
        run_train(config_from_args(TrainCommand, args), argv)
    except Error as e:
        print(f"tpil train: error: {e}", file=sys.stderr)
        return 2
    return 0
