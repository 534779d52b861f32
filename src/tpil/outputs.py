"""Output directories: the one place where ``--overwrite`` is decided.

A directory that tpil creates carries a marker file (``.tpil-output``, JSON with the kind of output). With
``--overwrite`` tpil replaces only a directory that it wrote itself, of the same kind, and never one that
is, or holds, an input of the same command (``tpil imitate RUN --out RUN`` would otherwise delete the
trained run, ``tpil train --data d/x.h5 --out d`` the dataset). Callers run every other check first and
call :func:`prepare_output_dir` last, just before they write.

Directories written before the marker existed are recognised by the files their kind always writes
(``LEGACY_SIGNATURES``).

:func:`staged_output_dir` builds a whole output under a temporary sibling name and moves it into place
only when it is finished: an interrupted command leaves no output directory at all (Ctrl-C and SIGTERM
remove the temporary one; a kill -9's is removed by the next command writing the same output).
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from tpil.errors import TpilError

MARKER = ".tpil-output"
LEGACY_SIGNATURES = {"train": ("config.json",), "imitate": ("reward_config.json",)}


def _resolved(p: str | os.PathLike[str]) -> Path:
    return Path(p).expanduser().resolve()


def written_by_tpil(path: Path, kind: str) -> bool:
    """Whether ``path`` is a directory that tpil wrote as an output of ``kind``."""
    marker = path / MARKER
    if marker.is_file():
        try:
            return bool(json.loads(marker.read_text()).get("kind") == kind)
        except (json.JSONDecodeError, AttributeError, UnicodeDecodeError):
            return False
    sig = LEGACY_SIGNATURES.get(kind, ())
    return bool(sig) and all((path / name).is_file() for name in sig)


def check_output_dir(
    out: str | os.PathLike[str],
    kind: str,
    inputs: Iterable[str | os.PathLike[str]] = (),
    overwrite: bool = False,
    flag: str = "--out",
    finished: str | None = None,
) -> Path:
    """Refuse an output directory that may not be (re)written; touches nothing. Returns the path.
    ``finished``: the file a complete output of ``kind`` holds; tpil's own output without it is an
    unfinished one, which may be replaced without ``--overwrite``."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise TpilError(f"{flag}: {path} is a file; give a directory")
    res = _resolved(path)
    for item in inputs:
        inp = _resolved(item)
        if inp == res or res in inp.parents:
            raise TpilError(
                f"{flag}: {path} holds {item}, an input of this command; pick another {flag} directory"
            )
    if path.is_dir() and any(path.iterdir()):
        if finished and written_by_tpil(path, kind) and not (path / finished).exists():
            return path  # tpil's own output, never finished (killed before it was staged): replaceable
        if not overwrite:
            raise TpilError(f"{flag}: {path} is not empty; pass --overwrite to replace it")
        if not written_by_tpil(path, kind):
            raise TpilError(
                f"{flag}: {path} was not written by tpil {kind} (no {MARKER} marker); --overwrite only "
                "replaces tpil's own outputs: remove it yourself or pick another directory"
            )
    return path


def prepare_output_dir(
    out: str | os.PathLike[str],
    kind: str,
    inputs: Iterable[str | os.PathLike[str]] = (),
    overwrite: bool = False,
    flag: str = "--out",
) -> Path:
    """:func:`check_output_dir`, then empty (``--overwrite``) or create the directory and mark it."""
    path = check_output_dir(out, kind, inputs, overwrite, flag)
    if path.is_dir() and any(path.iterdir()):
        shutil.rmtree(path)
    path.mkdir(parents=True, exist_ok=True)
    mark(path, kind)
    return path


def mark(path: Path, kind: str) -> None:
    """Mark ``path`` as an output of tpil ``kind`` (written atomically)."""
    tmp = path / f"{MARKER}.tmp-{os.getpid()}"
    tmp.write_text(json.dumps({"kind": kind, "tool": "tpil"}))
    os.replace(tmp, path / MARKER)


def stale_temps(parent: Path, pattern: str) -> list[Path]:
    """The ``parent/pattern`` entries named ``...-<pid>`` whose writer is gone (killed: a kill -9 cannot
    clean up after itself). Entries of live processes, this one included, are never returned."""
    stale = []
    for tmp in parent.glob(pattern):
        pid = tmp.name.rsplit("-", 1)[-1]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            stale.append(tmp)
        except PermissionError:  # alive, someone else's
            pass
    return stale


@contextmanager
def staged_output_dir(
    out: str | os.PathLike[str],
    kind: str,
    inputs: Iterable[str | os.PathLike[str]] = (),
    overwrite: bool = False,
    finished: str | None = None,
) -> Iterator[Path]:
    """Check ``out`` (:func:`check_output_dir`), yield a fresh, marked ``.NAME.tmp-<pid>`` beside it to
    write into, and when the body returns replace ``out`` with it. On an exception or interrupt the
    temporary directory is removed and ``out`` is left as it was."""
    final = check_output_dir(out, kind, inputs, overwrite, finished=finished)
    final.parent.mkdir(parents=True, exist_ok=True)
    for old in stale_temps(final.parent, f".{final.name}.*-*"):
        shutil.rmtree(old, ignore_errors=True)
    tmp = final.with_name(f".{final.name}.tmp-{os.getpid()}")
    old = final.with_name(f".{final.name}.old-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    mark(tmp, kind)
    try:
        yield tmp
        if final.exists():
            os.replace(final, old)
        os.replace(tmp, final)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.rmtree(old, ignore_errors=True)
