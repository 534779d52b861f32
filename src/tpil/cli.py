"""``tpil``: one sub-command per pipeline step. Bad input: one line on stderr, exit code 2.

Every command is one row of :data:`COMMANDS`: its config dataclass and the function that runs it, both
named by ``module:name`` and imported only when that command runs, so ``tpil --help`` loads neither torch
nor PyBullet. The flags, their help and their defaults come from the config's fields (:mod:`tpil.cliconfig`).
"""

from __future__ import annotations

import argparse
import atexit
import importlib
import os
import signal
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NoReturn

from tpil import __version__, errors
from tpil.cliconfig import add_config_args, config_from_args
from tpil.errors import TpilError


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad flag in one line (no usage block) and exits with 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


@dataclass(frozen=True)
class Command:
    """One sub-command: ``config`` and ``run`` as ``module:name``; ``run(config)`` does the work."""

    config: str
    run: str
    help: str
    positional: tuple[str, ...] = ()
    required: tuple[str, ...] = ()


COMMANDS: dict[str, Command] = {
    "collect": Command("tpil.data.collect:CollectConfig", "tpil.data.collect:run_collect",
                       "record expert trajectories (FPV + TPV) into an HDF5 dataset", ("env",), ("out",)),
    "info": Command("tpil.data.summary:InfoConfig", "tpil.data.summary:run_info", "summarise a dataset",
                    ("file",)),
    "export-video": Command("tpil.viz.video:ExportVideoConfig", "tpil.viz.video:run_export_video",
                            "write an mp4/GIF grid of all views of one trajectory", ("file",)),
    "train": Command("tpil.train.command:TrainCommand", "tpil.train.command:run_train",
                     "train a representation (dual AE or TCN) on a dataset's train split"),
    "evaluate": Command("tpil.evaluate:EvaluateConfig", "tpil.evaluate:run_evaluate",
                        "alignment error of trained runs on the test split", ("runs",)),
    "imitate": Command("tpil.rl.config:ImitateConfig", "tpil.rl.imitate:run_imitate",
                       "PPO from one demonstration with the embedding reward", ("run",)),
    "reward-check": Command("tpil.rl.check_config:RewardCheckConfig", "tpil.viz.reward:run_reward_check",
                            "score expert, noisy and random rollouts with the learned reward", ("run",)),
    "reproduce": Command("tpil.reproduce.command:ReproduceConfig", "tpil.reproduce.run:run_reproduce",
                         "train and evaluate every row of a paper table"),
    "import": Command("tpil.data.importers:ImportConfig", "tpil.data.importers:run_import",
                      "read synchronized multi-view recordings into a tpil dataset", ("format", "src"),
                      ("out",)),
    "merge": Command("tpil.data.merge:MergeConfig", "tpil.data.merge:run_merge",
                     "join the shards of one collection (collect --shard i/n)", ("files",), ("out",)),
    "export": Command("tpil.data.importers:ExportConfig", "tpil.data.importers:run_export",
                      "write a tpil dataset as folders of frames (ftpv layout)", ("format", "file", "dest")),
    "figures": Command("tpil.viz.figures:FiguresConfig", "tpil.viz.figures:run_figures_command",
                       "draw the figures of a training run, an imitation run or results", ("path",)),
    "report": Command("tpil.report:ReportConfig", "tpil.report:run_report",
                      "write one self-contained HTML page of a results folder", ("results",)),
    "demo": Command("tpil.demo:DemoConfig", "tpil.demo:run_demo",
                    "run the pipeline end to end on a small built-in default"),
}  # fmt: skip


def _load(entry: str) -> Any:
    module, _, name = entry.partition(":")
    return getattr(importlib.import_module(module), name)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of every command, or with ``only`` of that one command's flags (the others are listed
    with their help line, and their configs are not imported)."""
    ap = _Parser(prog="tpil", description="Third-person imitation learning with egomotion.")
    ap.add_argument("--version", action="version", version=f"tpil {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, c in COMMANDS.items():
        p = sub.add_parser(name, help=c.help, description=c.help)
        if only is None or name == only:
            add_config_args(p, _load(c.config), positional=c.positional, required=c.required)
    return ap


def _command_of(argv: Sequence[str]) -> str | None:
    """The sub-command ``argv`` names (its first word that is one), if any."""
    return next((a for a in argv if a in COMMANDS), None)


_default_unraisable = sys.unraisablehook


def _quiet_unraisable(u: Any) -> None:
    """An interrupt that lands inside PyBullet's client constructor leaves a half-built client whose
    ``__del__`` fails at exit; that is not an error of the run, so it prints nothing (others still do)."""
    if "BulletClient.__del__" in repr(getattr(u, "object", "")):
        return
    _default_unraisable(u)


class Terminated(KeyboardInterrupt):
    """SIGTERM, unwinding like Ctrl-C."""


def _terminate(signum: int, frame: object) -> None:
    """SIGTERM (a batch system stopping the job) unwinds like Ctrl-C, so temporary files are removed."""
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:

    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser(_command_of(argv) or "").parse_args(argv)  # "": no command: no configs imported
    signal.signal(signal.SIGTERM, _terminate)
    sys.unraisablehook = _quiet_unraisable
    command = COMMANDS[args.command]
    try:
        _load(command.run)(config_from_args(_load(command.config), args))
    except TpilError as e:
        print(f"tpil {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        print(f"tpil {args.command}: interrupted; nothing half-written was kept", file=sys.stderr)
        return 143 if isinstance(e, Terminated) else 130
    return 0


def entry() -> None:
    """The ``tpil`` command. After an interrupt every command has already removed what it had half-written
    (its ``finally`` blocks ran before ``main`` returned), so the process ends at once with 130 (or 143):
    CPython keeps a flag when a KeyboardInterrupt passes through certain C-level calls (measured: 1 in 5
    Ctrl-Cs landing 0.6-0.85 s into ``imitate``) and then ends the process by SIGINT after the exception
    was handled, whatever ``main`` returned."""
    code = main()
    if errors.HDF5_WRITE_FAILED:  # h5py's exit handler crashes on a file whose write failed: skip it
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    if code in (130, 143):
        try:  # what a normal exit would run: multiprocessing joins its workers and frees its semaphores
            atexit._run_exitfuncs()
        except KeyboardInterrupt:
            pass
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    entry()
