"""Shared by the fault tests: the CLI called in-process (``tpil.cli.main``, no interpreter start per case),
the "one line, exit 2, no traceback" check, and a snapshot of a folder to prove nothing was written."""

from __future__ import annotations

import contextlib
import io
import signal
import sys
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Result:
    code: int
    out: str
    err: str


def cli(*argv: str | Path) -> Result:
    """``tpil ARGV`` in this process. An exception other than argparse's exit escapes to the test (it would
    be a traceback on the command line). The SIGTERM handler and unraisable hook main installs are undone."""
    from tpil.cli import main

    out, err = io.StringIO(), io.StringIO()
    handler, hook = signal.getsignal(signal.SIGTERM), sys.unraisablehook
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main([str(a) for a in argv])
    except SystemExit as e:  # argparse
        code = int(e.code or 0)
    finally:
        signal.signal(signal.SIGTERM, handler)
        sys.unraisablehook = hook
    return Result(code, out.getvalue(), err.getvalue())


def assert_refused(r: Result, *needles: str) -> None:
    """Exit 2, one line on stderr holding every needle, no traceback."""
    lines = r.err.strip().splitlines()
    assert r.code == 2, (r.code, r.err[-2000:])
    assert len(lines) == 1 and "Traceback" not in r.err, r.err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """``{relative path: (size, mtime_ns)}`` of everything under ``root`` (folders too)."""
    return {str(p.relative_to(root)): (p.stat().st_size if p.is_file() else -1, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*"))}  # fmt: skip


def train_tiny(data: Path, out: Path, **kw: object) -> Path:
    """A one-step dual-AE run of width 4 on ``data`` (seconds on a CPU)."""
    from tpil.train import TrainConfig, train

    settings = {"steps": 1, "k": 4, "xi": 2, "groups": 1, "h_groups": 1, "h_views": 2, "width": 4, **kw}
    train(TrainConfig(data=str(data), out=str(out), **settings), progress=False)  # type: ignore[arg-type]
    return out


def point_run_at(run: Path, data: Path) -> None:
    """Make ``run``'s config.json name ``data`` as its dataset (for commands without a --data flag)."""
    import json

    config = json.loads((run / "config.json").read_text())
    config["data"] = {**config["data"], "path": str(data.resolve())}
    config["data"].pop("path_from_run", None)
    (run / "config.json").write_text(json.dumps(config))


def default_sigint() -> None:
    """``preexec_fn`` for a child that a test Ctrl-Cs: a job started in the background by a non-interactive
    shell inherits SIGINT ignored (POSIX), and Python then installs no Ctrl-C handler; restore the default
    that a terminal's foreground job has."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
