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

import atexit
import errno
import json
import os
import shutil
import socket
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from tpil.errors import TpilError

MARKER = ".tpil-output"
DISK_ERRORS = {  # errno -> (what happened, what to do)
    errno.ENOSPC: ("the disk is full", "free space or choose another"),
    errno.EFBIG: ("the file-size limit was reached", "raise the limit (ulimit -f) or choose another"),
    errno.EDQUOT: ("the disk quota is exceeded", "free space or choose another"),
    errno.EROFS: ("the file system is read-only", "choose another"),
    errno.EACCES: ("permission denied", "choose another"),
    errno.EPERM: ("permission denied", "choose another"),
}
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
    check_output_dir(out, kind, inputs, overwrite, flag)
    Claim(out, flag).hold_until_exit()  # a second writer of ``out`` is refused until this process ends
    path = check_output_dir(out, kind, inputs, overwrite, flag)  # again: it may have appeared meanwhile
    try:
        if path.is_dir() and any(path.iterdir()):
            shutil.rmtree(path)
        path.mkdir(parents=True, exist_ok=True)
        mark(path, kind)
    except OSError as e:
        raise disk_error(e, path, flag) from None
    return path


def mark(path: Path, kind: str) -> None:
    """Mark ``path`` as an output of tpil ``kind`` (written atomically)."""
    tmp = path / f"{MARKER}.tmp-{os.getpid()}"
    tmp.write_text(json.dumps({"kind": kind, "tool": "tpil"}))
    os.replace(tmp, path / MARKER)


def gone(pid: int) -> bool:
    """Whether no process ``pid`` runs on this machine (one of another user's counts as running)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # alive, someone else's
        return False
    return False


def nearest_existing(path: str | os.PathLike[str]) -> Path:
    """``path`` or its nearest ancestor that exists: where a new output would be created."""
    probe = Path(path)
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    return probe


def stale_temps(parent: Path, pattern: str) -> list[Path]:
    """The ``parent/pattern`` entries named ``...-<pid>`` whose writer is gone (killed: a kill -9 cannot
    clean up after itself). Entries of live processes, this one included, are never returned."""
    found = []
    for tmp in parent.glob(pattern):
        pid = tmp.name.rsplit("-", 1)[-1]
        if pid.isdigit() and int(pid) != os.getpid() and gone(int(pid)):
            found.append(tmp)
    return found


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
    with Claim(final):
        replace = final.exists() and (overwrite or bool(finished and not (final / finished).exists()))
        try:
            final.parent.mkdir(parents=True, exist_ok=True)
            for old in stale_temps(final.parent, f".{final.name}.*-*"):
                shutil.rmtree(old, ignore_errors=True)
            tmp = final.with_name(f".{final.name}.tmp-{os.getpid()}")
            old = final.with_name(f".{final.name}.old-{os.getpid()}")
            shutil.rmtree(tmp, ignore_errors=True)
            tmp.mkdir()
            mark(tmp, kind)
        except OSError as e:
            raise disk_error(e, final) from None
        try:
            yield tmp
            if replace and final.exists():
                os.replace(final, old)
            publish(tmp, final, overwrite=False)  # never onto what another writer made meanwhile
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
            shutil.rmtree(old, ignore_errors=True)


def disk_error(e: OSError, path: str | os.PathLike[str], flag: str = "--out") -> TpilError:
    """One line for a write to ``path`` that the file system refused (full, over a size limit or quota,
    read-only, not permitted), naming the flag that chooses another place."""
    why, todo = DISK_ERRORS.get(e.errno or 0, (e.strerror or str(e), "choose another"))
    return TpilError(f"{flag}: cannot write {path} ({why}); nothing half-written was kept: {todo} {flag}")


def _owner() -> dict[str, object]:
    return {"host": socket.gethostname(), "pid": os.getpid(), "started": time.strftime("%Y-%m-%d %H:%M:%S")}


def stale(info: dict[str, object]) -> bool:
    """Whether a claim was left by a process of this machine that is gone (kill -9). A claim made on
    another machine is never taken over: its process may still be running there."""
    pid = info.get("pid")
    return info.get("host") == socket.gethostname() and isinstance(pid, int) and gone(pid)


def _ours(info: dict[str, object]) -> bool:
    return info.get("host") == socket.gethostname() and info.get("pid") == os.getpid()


def read_claim(lock: Path) -> dict[str, object]:
    try:
        info = json.loads(lock.read_text())
        return info if isinstance(info, dict) else {}
    except (OSError, ValueError):
        return {}


def create_exclusive(lock: Path) -> bool:
    """Create ``lock`` naming this process (host, pid, start), only if it does not exist: ``O_EXCL``."""
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        return False
    with os.fdopen(fd, "w") as f:
        json.dump(_owner(), f)
    return True


class Claim:
    """The right to write ``path``, held by one process at a time: an ``O_EXCL`` lock file
    ``.NAME.lock`` beside it, naming the holder's host, pid and start. A second writer of the same path
    is refused at once, naming the first; a lock left by a killed process of this machine is taken over.

    :param path: the output (a file or a directory). :param flag: the flag that chose it, for messages."""

    def __init__(self, path: str | os.PathLike[str], flag: str = "--out") -> None:
        self.path = Path(path)
        self.flag = flag
        self.lock = self.path.with_name(f".{self.path.name}.lock")
        self.held = False

    def acquire(self) -> Claim:
        try:
            self.lock.parent.mkdir(parents=True, exist_ok=True)
            mine = create_exclusive(self.lock)
            if not mine and _ours(read_claim(self.lock)):  # this process claimed it before: re-entrant
                return self
            if not mine and stale(read_claim(self.lock)):
                self.lock.unlink(missing_ok=True)
                mine = create_exclusive(self.lock)
        except OSError as e:
            raise disk_error(e, self.path, self.flag) from None
        if not mine:
            other = read_claim(self.lock)
            who = (
                f"pid {other.get('pid', '?')} on {other.get('host', '?')}, since {other.get('started', '?')}"
            )
            raise TpilError(
                f"{self.flag}: {self.path} is being written by another tpil process ({who}); wait for it "
                f"or choose another {self.flag} (if no such process runs, remove {self.lock})"
            )
        self.held = True
        return self

    def release(self) -> None:
        if self.held:
            self.lock.unlink(missing_ok=True)
            self.held = False

    def hold_until_exit(self) -> Claim:
        """:meth:`acquire`, released when the process exits (for outputs written over a whole command)."""
        self.acquire()
        atexit.register(self.release)
        return self

    def __enter__(self) -> Claim:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def kept_name(final: Path) -> Path:
    """Where a result is kept when another writer took its name meanwhile: ``NAME.mine-PID.EXT``."""
    return final.with_name(f"{final.stem}.mine-{os.getpid()}{final.suffix}")


def publish(tmp: Path, final: Path, overwrite: bool, flag: str = "--out") -> Path:
    """Move the finished ``tmp`` to ``final``. With ``overwrite`` it replaces what is there; without, it
    never replaces a file or directory that appeared meanwhile (a hard link for files, a rename onto a
    non-empty directory for directories: both fail rather than replace): this result is then kept under
    :func:`kept_name` and the error says so."""
    if overwrite:
        os.replace(tmp, final)
        return final
    try:
        if tmp.is_dir():
            os.rename(tmp, final)  # onto an empty directory it succeeds, onto a non-empty one it fails
        else:
            _link_or_move(tmp, final)
        return final
    except OSError as e:
        if e.errno not in (errno.EEXIST, errno.ENOTEMPTY, errno.EISDIR, errno.ENOTDIR):
            raise
    kept = kept_name(final)
    os.replace(tmp, kept)
    raise TpilError(f"{flag}: {final} was created by another writer while this command ran; it is left as "
                    f"it is, and this command's result is kept as {kept}")  # fmt: skip


def _link_or_move(tmp: Path, final: Path) -> None:
    """``tmp`` to ``final`` unless ``final`` exists (FileExistsError): a hard link, atomic; on a file
    system without hard links, a check and then a rename (a window of microseconds)."""
    try:
        os.link(tmp, final)  # fails if final exists, whoever made it
    except OSError as e:
        if e.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.EMLINK):
            raise
        if final.exists():
            raise FileExistsError(errno.EEXIST, "exists", str(final)) from None
        os.rename(tmp, final)
        return
    tmp.unlink()


def export_folder(dest: str | os.PathLike[str], write: Callable[[Path], int]) -> int:
    """An export into the new folder ``dest`` (refused when it holds anything): ``write(tmp)`` fills a
    temporary sibling, which is then published under its name and never onto a folder made meanwhile;
    a full disk is one line naming DEST. Returns what ``write`` returns."""
    out = Path(dest)
    if out.exists() and any(out.iterdir()):
        raise TpilError(f"{out}: exists and is not empty; export into a new folder")
    with Claim(out, "DEST"):
        tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
        try:
            n = write(tmp)
            publish(tmp, out, overwrite=False, flag="DEST")
        except OSError as e:
            raise disk_error(e, out, "DEST") from None
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return n
