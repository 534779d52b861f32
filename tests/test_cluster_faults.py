"""Faults of running tpil as many processes on shared disks: two writers of one output, a full disk or a
file-size limit, read-only inputs. Every test starts real ``tpil`` processes."""

from __future__ import annotations

import json
import os
import resource
import shutil
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import h5py
import pytest

from tpil.data.writer import DatasetWriter
from tpil.errors import TpilError
from tpil.outputs import Claim, publish, staged_output_dir

TPIL = [sys.executable, "-m", "tpil.cli"]
TINY_TRAIN = ["--steps", "2", "--k", "4", "--xi", "2", "--groups", "2", "--h-groups", "2", "--h-views", "2",
              "--width", "4", "--eval-every", "2", "--quiet"]  # fmt: skip


def tpil(
    *args: str, cwd: Path, limit: int | None = None, timeout: float = 300
) -> subprocess.CompletedProcess:
    """Run the CLI; ``limit``: a file-size limit in bytes (``ulimit -f``) for the process."""

    def cap() -> None:
        if limit is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return subprocess.run([*TPIL, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          preexec_fn=cap)  # fmt: skip


def one_line(r: subprocess.CompletedProcess, *says: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    for s in says:
        assert s in lines[0], lines[0]


def leftovers(folder: Path) -> list[str]:
    """Temporary files, lock files and kept copies anywhere under ``folder``."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                  if ".tmp-" in p.name or p.name.endswith(".lock") or ".mine-" in p.name)  # fmt: skip


@pytest.fixture(scope="module")
def work(tiny_dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with the tiny dataset, a trained run and a results folder with one figure (for report)."""
    import imageio.v3 as iio
    import numpy as np

    d = tmp_path_factory.mktemp("cluster")
    shutil.copy(tiny_dataset, d / "d.h5")
    r = tpil("train", "--data", "d.h5", "--out", "run", *TINY_TRAIN, cwd=d)
    assert r.returncode == 0, r.stderr
    (d / "res" / "figures").mkdir(parents=True)  # noise: a PNG of ~27 KB that no compression shrinks
    noise = np.random.default_rng(0).integers(0, 256, (96, 96, 3), dtype=np.uint8)
    iio.imwrite(d / "res" / "figures" / "noise.png", noise)
    return d


def held_by_a_live_process(out: Path) -> None:
    """The lock of ``out`` as another live process of this machine would hold it (pid 1 is always alive)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    lock = out.with_name(f".{out.name}.lock")
    lock.write_text(json.dumps({"host": socket.gethostname(), "pid": 1, "started": "2026-01-01 00:00:00"}))


WRITERS = {  # output kind -> (its output, the command that writes it)
    "collect": ("new.h5", ["collect", "panda", "--trajectories", "1", "--views", "2", "--size", "16",
                           "--workers", "1", "--out", "new.h5", "--quiet"]),
    "merge": ("merged.h5", ["merge", "d.h5", "--out", "merged.h5"]),
    "train": ("run2", ["train", "--data", "d.h5", "--out", "run2", *TINY_TRAIN]),
    "train --resume": ("run", ["train", "--data", "d.h5", "--out", "run", *TINY_TRAIN[2:], "--steps", "3",
                               "--resume"]),
    "imitate": ("imit", ["imitate", "run", "--steps", "16", "--n-envs", "1", "--vec", "dummy",
                         "--check-episodes", "0", "--eval-every", "16", "--eval-episodes", "1",
                         "--final-episodes", "1", "--out", "imit", "--quiet"]),
    "reward-check": ("rc", ["reward-check", "run", "--episodes", "2", "--reward", "progress", "--out", "rc"]),
    "figures": ("figs", ["figures", "run", "--out", "figs"]),
    "report": ("report.html", ["report", "res", "--out", "report.html"]),
    "export": ("frames", ["export", "ftpv", "d.h5", "frames"]),
    "export-video": ("v.gif", ["export-video", "d.h5", "--traj", "traj_0000", "--out", "v.gif"]),
}  # fmt: skip


@pytest.mark.parametrize("kind", list(WRITERS))
def test_a_second_writer_is_refused_naming_the_first(kind: str, work: Path) -> None:
    out, args = WRITERS[kind]
    held_by_a_live_process(work / out)
    before = sorted(p.name for p in work.iterdir())
    try:
        r = tpil(*args, cwd=work)
        one_line(r, "is being written by another tpil process (pid 1 on", out)
        assert sorted(p.name for p in work.iterdir()) == before  # nothing made, nothing replaced
    finally:
        (work / f".{Path(out).name}.lock").unlink()
    if kind == "merge":  # and once the lock is gone, the command runs
        r = tpil(*args, cwd=work)
        assert r.returncode == 0, r.stderr
        assert not leftovers(work)
        (work / out).unlink()


def test_two_evaluations_of_one_run_both_finish_and_leave_one_whole_result(work: Path) -> None:
    """``evaluate``'s ``eval*.json`` is a cache each evaluation replaces atomically (not claimed)."""
    procs = [subprocess.Popen([*TPIL, "evaluate", "run", "--no-probes"], cwd=work, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]  # fmt: skip
    assert [p.wait(timeout=300) for p in procs] == [0, 0]
    result = json.loads((work / "run" / "eval.json").read_text())
    assert result["run"] == "run" and result["split"] == "test" and "alignment_error" in result  # whole
    assert not leftovers(work)


def test_a_lock_left_by_a_killed_process_is_taken_over(work: Path) -> None:
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    lock = work / ".taken.h5.lock"
    lock.write_text(json.dumps({"host": socket.gethostname(), "pid": int(dead.stdout), "started": "-"}))
    r = tpil("merge", "d.h5", "--out", "taken.h5", cwd=work)
    assert r.returncode == 0, r.stderr
    assert (work / "taken.h5").exists() and not lock.exists()
    (work / "taken.h5").unlink()


def test_two_collects_at_once_one_wins_and_the_other_says_so(tmp_path: Path) -> None:
    """The race of the issue: two collects of different seeds into one file, started together."""
    args = ["collect", "panda", "--trajectories", "2", "--views", "2", "--size", "16", "--workers", "1",
            "--out", "same.h5", "--quiet"]  # fmt: skip
    procs = [subprocess.Popen([*TPIL, *args, "--seed", str(s)], cwd=tmp_path, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for s in (1, 2)]  # fmt: skip
    results = [(p.wait(timeout=300), p.stderr.read()) for p in procs]  # type: ignore[union-attr]
    codes = sorted(c for c, _ in results)
    assert codes == [0, 2], results
    winner = 1 + [c for c, _ in results].index(0)
    loser_says = next(err for c, err in results if c == 2).strip().splitlines()
    assert len(loser_says) == 1
    assert "is being written by another tpil process" in loser_says[0] or "already exists" in loser_says[0]
    with h5py.File(tmp_path / "same.h5") as f:  # the file is the winner's, whole
        assert json.loads(f.attrs["config"])["seed"] == winner
        assert f.attrs["num_trajectories"] == 2
    assert not leftovers(tmp_path)


def test_a_file_that_appears_meanwhile_is_never_replaced(tmp_path: Path) -> None:
    final = tmp_path / "x.h5"
    w = DatasetWriter(final, "import", 16, 10.0, {})
    final.write_bytes(b"someone else's")
    with pytest.raises(TpilError, match="created by another writer") as e:
        w.close()
    assert final.read_bytes() == b"someone else's"
    kept = tmp_path / f"x.mine-{os.getpid()}.h5"
    assert str(kept) in str(e.value) and h5py.is_hdf5(kept)
    # a directory: the same
    out = tmp_path / "imit"
    with pytest.raises(TpilError, match="created by another writer"):
        with staged_output_dir(out, "imitate") as tmp:
            (tmp / "imitate.json").write_text("{}")
            out.mkdir()
            (out / "theirs.json").write_text("{}")
    assert [p.name for p in out.iterdir()] == ["theirs.json"]
    assert (tmp_path / f"imit.mine-{os.getpid()}" / "imitate.json").exists()
    # with overwrite, the writer replaces, as asked
    src = tmp_path / "a"
    src.write_text("new")
    publish(src, final, overwrite=True)
    assert final.read_text() == "new"


def test_claims_are_exclusive_and_reentrant(tmp_path: Path) -> None:
    out = tmp_path / "o"
    with Claim(out):
        Claim(out).acquire()  # the same process again: allowed (a run trained twice by one reproduce)
        code = f"from tpil.outputs import Claim; Claim({str(out)!r}).acquire()"
        child = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert child.returncode == 1 and f"pid {os.getpid()}" in child.stderr
    assert not (tmp_path / ".o.lock").exists()


# --- a full disk, a file-size limit --------------------------------------------------------------------


def test_a_dataset_over_the_file_size_limit_is_one_line_and_keeps_the_old_file(work: Path) -> None:
    old = (work / "d.h5").read_bytes()
    shutil.copy(work / "d.h5", work / "big.h5")
    args = ["collect", "panda", "--trajectories", "4", "--size", "32", "--workers", "1", "--out", "big.h5",
            "--overwrite", "--quiet"]  # fmt: skip
    r = tpil(*args, cwd=work, limit=64 * 1024)
    one_line(r, "--out: cannot write big.h5", "file-size limit", "ulimit -f")
    assert (work / "big.h5").read_bytes() == old  # the complete earlier file, untouched
    assert not leftovers(work)
    (work / "big.h5").unlink()


def test_a_failed_hdf5_write_past_the_checks_is_one_line_too(work: Path) -> None:
    """The checks before each trajectory off, so that HDF5 itself hits the limit mid-write: still one
    line, exit 2, no temporary file, and no crash in HDF5's clean-up (it segfaulted before)."""
    code = ("import sys; from tpil.data.writer import DatasetWriter; "
            "DatasetWriter._check_room = lambda s, n: None; "
            "from tpil.cli import entry; sys.argv = ['tpil'] + sys.argv[1:]; entry()")  # fmt: skip
    args = ["collect", "panda", "--trajectories", "4", "--size", "32", "--workers", "1", "--out", "hdf.h5",
            "--quiet"]  # fmt: skip

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, 64 * 1024))

    r = subprocess.run([sys.executable, "-c", code, *args], cwd=work, capture_output=True, text=True,
                       preexec_fn=cap, timeout=300)  # fmt: skip
    one_line(r, "--out: cannot write hdf.h5", "file-size limit")
    assert not (work / "hdf.h5").exists() and not leftovers(work)


def test_a_checkpoint_over_the_limit_is_one_line_and_the_run_does_not_look_finished(work: Path) -> None:
    r = tpil("train", "--data", "d.h5", "--out", "capped", *TINY_TRAIN[:-3], "--width", "16", "--quiet",
             cwd=work, limit=32 * 1024)  # fmt: skip
    one_line(r, "cannot write capped/", "file-size limit")
    assert not (work / "capped" / "train_summary.json").exists()
    assert not leftovers(work)
    shutil.rmtree(work / "capped")


def test_a_report_over_the_limit_is_one_line_and_keeps_the_old_page(work: Path) -> None:
    (work / "page.html").write_text("<html>the old page</html>")
    r = tpil("report", "res", "--out", "page.html", cwd=work, limit=8 * 1024)
    one_line(r, "--out: cannot write page.html", "file-size limit")
    assert (work / "page.html").read_text() == "<html>the old page</html>"
    assert not leftovers(work)


def mount_tmpfs(where: Path, size: str) -> None:
    """A small tmpfs at ``where`` (root only); the test is skipped where mounting is not allowed."""
    where.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)], capture_output=True
    )
    if r.returncode:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.decode().strip() or 'not root'})")


def unmount(where: Path) -> None:
    subprocess.run(["umount", "-l", str(where)], capture_output=True)


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    disk = tmp_path / "small"
    mount_tmpfs(disk, "2m")
    yield disk
    unmount(disk)


def test_a_full_disk_is_one_line_for_a_dataset_and_a_checkpoint(small_disk: Path, work: Path) -> None:
    args = ["collect", "panda", "--trajectories", "12", "--size", "64", "--workers", "1", "--quiet",
            "--out", str(small_disk / "full.h5")]  # fmt: skip
    one_line(tpil(*args, cwd=work), "cannot write", "the disk is full", "free space")
    assert list(small_disk.iterdir()) == []
    ballast = small_disk / "ballast"  # leave ~40 KB: the run's config fits, its weights do not
    free = shutil.disk_usage(small_disk).free
    ballast.write_bytes(b"\0" * max(0, free - 40 * 1024))
    r = tpil("train", "--data", "d.h5", "--out", str(small_disk / "run"), *TINY_TRAIN[:-3], "--width", "16",
             "--quiet", cwd=work)  # fmt: skip
    one_line(r, "the disk is full")
    assert not (small_disk / "run" / "train_summary.json").exists()
    assert not leftovers(small_disk)


@pytest.fixture(scope="module")
def read_only(work: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """The dataset and the run on a file system remounted read-only."""
    ro = tmp_path_factory.mktemp("ro") / "mnt"
    mount_tmpfs(ro, "20m")
    shutil.copy(work / "d.h5", ro / "d.h5")
    shutil.copytree(work / "run", ro / "run")  # its config still names work/d.h5 (by absolute path)
    subprocess.run(["mount", "-o", "remount,ro", str(ro)], check=True)
    yield ro
    unmount(ro)


SLOW = pytest.mark.slow


@pytest.mark.parametrize(
    "args",
    [
        ["info", "{ro}/d.h5"],
        ["train", "--data", "{ro}/d.h5", "--out", "ro-train", *TINY_TRAIN],
        ["evaluate", "{ro}/run", "--out", "ro-evals"],
        pytest.param(["figures", "{ro}/run", "--out", "ro-figs"], marks=SLOW),
        pytest.param(["imitate", "{ro}/run", "--steps", "16", "--n-envs", "1", "--vec", "dummy",
                      "--check-episodes", "0", "--eval-every", "16", "--eval-episodes", "1",
                      "--final-episodes", "1", "--out", "ro-imit", "--quiet"], marks=SLOW),
        pytest.param(["reward-check", "{ro}/run", "--episodes", "2", "--reward", "progress",
                      "--out", "ro-rc"], marks=SLOW),
        pytest.param(["export-video", "{ro}/d.h5", "--traj", "traj_0000", "--out", "ro.gif"], marks=SLOW),
    ],
    ids=lambda a: a[0],
)  # fmt: skip
def test_read_only_inputs_work_for_commands_that_only_read_them(args: list[str], read_only: Path,
                                                                  tmp_path: Path) -> None:  # fmt: skip
    r = tpil(*[a.replace("{ro}", str(read_only)) for a in args], cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["evaluate", "{ro}/run"], "choose a folder with --out"),
        pytest.param(["imitate", "{ro}/run", "--steps", "16", "--check-episodes", "0"], "read-only",
                     marks=SLOW),
        pytest.param(["reward-check", "{ro}/run", "--episodes", "2"], "read-only", marks=SLOW),
        pytest.param(["figures", "{ro}/run"], "--out", marks=SLOW),
    ],
    ids=lambda a: a[0] if isinstance(a, list) else "",
)  # fmt: skip
def test_writing_beside_a_read_only_input_names_out(args: list[str], says: str, read_only: Path,
                                                    tmp_path: Path) -> None:  # fmt: skip
    r = tpil(*[a.replace("{ro}", str(read_only)) for a in args], cwd=tmp_path)
    one_line(r, says)


# --- a rank dies -----------------------------------------------------------------------------------------


@pytest.mark.slow
def test_a_killed_rank_ends_the_others_in_one_line_and_resume_continues(work: Path) -> None:
    args = ["train", "--data", "d.h5", "--out", "ranks", "--steps", "100000", "--k", "4", "--xi", "2",
            "--groups", "2", "--h-groups", "2", "--h-views", "2", "--width", "4", "--eval-every", "50000",
            "--ckpt-every", "10", "--nproc", "2", "--quiet"]  # fmt: skip
    pipe = subprocess.PIPE
    proc = subprocess.Popen(
        [*TPIL, *args], cwd=work, stdout=pipe, stderr=pipe, text=True, start_new_session=True
    )
    try:
        _kill_one_rank(proc, work, args)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, 9)


def _kill_one_rank(proc: subprocess.Popen, work: Path, args: list[str]) -> None:
    import time

    deadline = time.monotonic() + 240
    while not (work / "ranks" / "trainer.json").exists():  # the first checkpoint
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()  # type: ignore[union-attr]
        time.sleep(0.5)
    pattern = "-u -m tpil[.]train --data d.h5 --out ranks"  # the two ranks, not torchrun's agent
    ranks = subprocess.run(["pgrep", "-f", "--", pattern], capture_output=True, text=True).stdout.split()
    assert len(ranks) == 2, ranks
    os.kill(int(ranks[-1]), 9)
    t0 = time.monotonic()
    _, err = proc.communicate(timeout=120)
    assert time.monotonic() - t0 < 60  # bounded: torchrun stops the other rank
    lines = err.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, err[-3000:]
    assert "was killed by SIGKILL" in lines[0] and "--resume" in lines[0], lines[0]
    step = json.loads((work / "ranks" / "trainer.json").read_text())["step"]
    resumed = [a if a != "100000" else str(step + 10) for a in args]
    r = tpil(*resumed[:-1], "--resume", "--quiet", cwd=work)  # the eval and total steps: step + 10
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads((work / "ranks" / "train_summary.json").read_text())["steps"] == step + 10
