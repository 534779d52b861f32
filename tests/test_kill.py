"""kill -9 and Ctrl-C at seeded random moments, the real CLI in a subprocess on tiny data: what is left
never looks complete, and the next run works (collect, import), resumes bit for bit (train), starts clean
(imitate) or skips what was finished (reproduce). Three moments per test; slow (``make test-slow``)."""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from cli_harness import default_sigint
from safetensors.numpy import load_file

pytestmark = pytest.mark.slow
TPIL = [sys.executable, "-m", "tpil.cli"]
_RNG = random.Random(14)
MOMENTS = [round(_RNG.uniform(0.0, 1.5), 3) for _ in range(3)]  # seconds after the process got going
TINY_TRAIN = ["--k", "4", "--xi", "2", "--groups", "1", "--h-groups", "1", "--h-views", "2", "--width", "4",
              "--threads", "1", "--quiet"]  # fmt: skip


def tpil(*args: str | Path, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*TPIL, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=600)


def interrupt(args: list[str | Path], started: Callable[[], bool], delay: float,
              sig: int = signal.SIGKILL) -> subprocess.CompletedProcess[str]:  # fmt: skip
    """Start ``tpil ARGS``, wait until ``started()`` (or the process ends), ``delay`` seconds more, then send
    ``sig`` to its whole process group (as a terminal's Ctrl-C or a batch system's kill would)."""
    proc = subprocess.Popen([*TPIL, *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, preexec_fn=default_sigint)  # fmt: skip
    deadline = time.time() + 300
    while not started() and proc.poll() is None:
        assert time.time() < deadline, "never started"
        time.sleep(0.02)
    time.sleep(delay)
    if proc.poll() is None:
        os.killpg(proc.pid, sig)
    out, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(args, proc.returncode, out, err)


def _killed(r: subprocess.CompletedProcess[str]) -> bool:
    return r.returncode == -signal.SIGKILL


@pytest.mark.parametrize("moment", MOMENTS)
def test_kill_9_during_collect_leaves_no_file_and_the_rerun_works(tmp_path: Path, moment: float) -> None:
    out = tmp_path / "d.h5"
    args = ["collect", "panda", "--trajectories", "20", "--views", "2", "--size", "16", "--workers", "1",
            "--quiet", "--out", out]  # fmt: skip
    r = interrupt(args, lambda: bool(list(tmp_path.glob("d.h5.tmp-*"))), moment)
    assert _killed(r) and not out.exists(), r.stderr
    rerun = tpil(*args[:2], "--trajectories", "2", *args[4:])
    assert rerun.returncode == 0, rerun.stderr
    assert out.exists() and not list(tmp_path.glob("d.h5.tmp-*"))


@pytest.fixture(scope="module")
def ftpv_source(tiny_dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny dataset exported as ftpv folders, each trajectory copied 8 times (an import of seconds)."""
    from tpil.data.importers import export_ftpv

    src = tmp_path_factory.mktemp("ftpv") / "src"
    export_ftpv(str(tiny_dataset), str(src))
    for folder in sorted(src.iterdir()):
        for i in range(7):
            shutil.copytree(folder, src / f"{folder.name}_{i}")
    return src


@pytest.mark.parametrize("moment", MOMENTS)
def test_kill_9_during_import_leaves_no_file_and_the_rerun_works(
    ftpv_source: Path, tmp_path: Path, moment: float
) -> None:
    out = tmp_path / "i.h5"
    args: list[str | Path] = ["import", "ftpv", ftpv_source, "--out", out, "--quiet"]
    r = interrupt(args, lambda: bool(list(tmp_path.glob("i.h5.tmp-*"))), moment / 3)
    if not _killed(r):  # the import won the race: then it is complete
        assert r.returncode == 0 and out.exists(), r.stderr
        pytest.skip("the import finished before the kill")
    assert not out.exists()
    rerun = tpil(*args)
    assert rerun.returncode == 0, rerun.stderr
    from tpil.data.dataset import open_dataset

    with open_dataset(out) as ds:
        assert len(ds) == 40
    assert not list(tmp_path.glob("i.h5.tmp-*"))


def _train(data: Path, out: Path, *extra: str) -> list[str | Path]:
    return ["train", "--data", data, "--out", out, "--steps", "40", "--ckpt-every", "5", "--eval-every", "40",
            *TINY_TRAIN, *extra]  # fmt: skip


@pytest.fixture(scope="module")
def uninterrupted(tiny_dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    out = tmp_path_factory.mktemp("whole") / "run"
    r = tpil(*_train(tiny_dataset, out))
    assert r.returncode == 0, r.stderr
    return load_file(str(out / "model.safetensors"))


@pytest.mark.parametrize("moment", MOMENTS)
def test_kill_9_during_train_then_resume_gives_the_same_weights_bit_for_bit(
    tiny_dataset: Path, uninterrupted: dict[str, object], tmp_path: Path, moment: float
) -> None:
    out = tmp_path / "run"
    r = interrupt(_train(tiny_dataset, out), lambda: (out / "trainer.safetensors").exists(), moment / 2)
    assert _killed(r), "the run finished before the kill: make it longer"
    resumed = tpil(*_train(tiny_dataset, out, "--resume"))
    assert resumed.returncode == 0, resumed.stderr
    got = load_file(str(out / "model.safetensors"))
    assert got.keys() == uninterrupted.keys()
    assert all((got[k] == uninterrupted[k]).all() for k in got)  # type: ignore[attr-defined]


def test_ctrl_c_during_train_exits_130_in_one_line_and_keeps_the_checkpoint(
    tiny_dataset: Path, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    r = interrupt(_train(tiny_dataset, out), lambda: (out / "trainer.safetensors").exists(), MOMENTS[0] / 2,
                  signal.SIGINT)  # fmt: skip
    assert r.returncode == 130 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert (out / "trainer.safetensors").exists() and (out / "model.safetensors").exists()
    assert tpil(*_train(tiny_dataset, out, "--resume")).returncode == 0


@pytest.fixture(scope="module")
def imitation_run(tiny_dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from cli_harness import train_tiny

    return train_tiny(tiny_dataset, tmp_path_factory.mktemp("imitate") / "run")


def _imitate(run: Path, out: Path) -> list[str | Path]:
    return ["imitate", run, "--out", out, "--steps", "400", "--n-envs", "2", "--vec", "grouped",
            "--eval-every", "100", "--eval-episodes", "2", "--final-episodes", "2", "--n-steps", "50",
            "--batch-size", "50", "--episode-length", "10", "--quiet"]  # fmt: skip


def _imitate_started(out: Path) -> Callable[[], bool]:
    return lambda: bool(list(out.parent.glob(f".{out.name}.tmp-*/reward_config.json")))


@pytest.mark.parametrize("moment", MOMENTS)
def test_kill_9_during_imitate_leaves_no_out_dir_and_the_rerun_works(
    imitation_run: Path, tmp_path: Path, moment: float
) -> None:
    out = tmp_path / "im"
    r = interrupt(_imitate(imitation_run, out), _imitate_started(out), moment)
    assert _killed(r) and not out.exists(), r.stderr
    rerun = tpil(*_imitate(imitation_run, out))
    assert rerun.returncode == 0, rerun.stderr
    assert (out / "imitate.json").exists() and not list(tmp_path.glob(".im.*"))


def test_ctrl_c_during_imitate_exits_130_in_one_line_and_leaves_nothing(
    imitation_run: Path, tmp_path: Path
) -> None:
    out = tmp_path / "im"
    r = interrupt(_imitate(imitation_run, out), _imitate_started(out), MOMENTS[1], signal.SIGINT)
    assert r.returncode == 130 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, (
        r.stderr
    )
    assert list(tmp_path.iterdir()) == []


def test_an_unfinished_imitation_dir_of_tpil_is_replaced_without_overwrite(
    imitation_run: Path, tmp_path: Path
) -> None:
    """What an older tpil left when killed: its marker, a reward config, no imitate.json."""
    from tpil.outputs import mark

    out = tmp_path / "im"
    out.mkdir()
    mark(out, "imitate")
    (out / "reward_config.json").write_text("{}")
    r = tpil(*_imitate(imitation_run, out))
    assert r.returncode == 0 and (out / "imitate.json").exists(), r.stderr
    again = tpil(*_imitate(imitation_run, out))  # a finished one is kept: --overwrite is needed
    assert again.returncode == 2 and "--overwrite" in again.stderr


def _reproduce(data: Path, out: Path) -> list[str | Path]:
    sets = [
        x for kv in ("k=4", "xi=2", "groups=2", "h_groups=2", "h_views=2", "width=4") for x in ("--set", kv)
    ]
    return ["reproduce", "--table", "1", "--data", data, "--out", out, "--steps", "2", "--seeds", "0",
            "--jobs", "1", *sets]  # fmt: skip


@pytest.mark.parametrize("moment", MOMENTS)
def test_kill_9_during_reproduce_then_the_rerun_skips_finished_rows(
    tiny_dataset: Path, tmp_path: Path, moment: float
) -> None:
    done = lambda: sorted(tmp_path.glob("table1/*/train_summary.json"))  # noqa: E731
    r = interrupt(_reproduce(tiny_dataset, tmp_path), lambda: bool(done()), moment)
    finished = {p: p.stat().st_mtime_ns for p in done()}
    assert _killed(r) and finished and not (tmp_path / "table1.json").exists(), r.stderr
    rerun = tpil(*_reproduce(tiny_dataset, tmp_path))
    assert rerun.returncode == 0, rerun.stderr
    assert {p: p.stat().st_mtime_ns for p in finished} == finished  # not trained again
    assert len(done()) == 5 and (tmp_path / "table1.json").exists()
