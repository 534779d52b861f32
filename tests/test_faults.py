"""Attacks on tpil's promises: damaged files give one line and exit 2, kill -9 and SIGTERM leave nothing
that looks complete (and the next run cleans up), metadata never claims what the weights are not."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
from cli_harness import assert_refused, cli, default_sigint, snapshot, train_tiny

from tpil.data.dataset import open_dataset
from tpil.errors import DatasetError

TPIL = [sys.executable, "-m", "tpil.cli"]


def tpil(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*TPIL, *args], capture_output=True, text=True, cwd=cwd)


def _del(key: str) -> Callable[[h5py.File], None]:
    return lambda f: f["trajectories"][sorted(f["trajectories"])[0]].__delitem__(key)


def _replace_tpv(fn: Callable[[np.ndarray], np.ndarray]) -> Callable[[h5py.File], None]:
    def go(f: h5py.File) -> None:
        g = f["trajectories"][sorted(f["trajectories"])[0]]
        t = fn(g["tpv"][:])
        del g["tpv"]
        g["tpv"] = t

    return go


DAMAGE = {
    "no tpv": (_del("tpv"), "has no 'tpv' array"),
    "no fpv": (_del("fpv"), "has no 'fpv' array"),
    "no split": (lambda f: f["trajectories"]["traj_0000"].attrs.__delitem__("split"), "attribute split"),
    "no env_id": (lambda f: f.attrs.__delitem__("env_id"), "env_id"),
    "image_size as a string": (
        lambda f: f.attrs.__setitem__("image_size", "32"),
        "image_size must be an integer",
    ),
    "tpv shorter than fpv": (_replace_tpv(lambda t: t[:, :3]), "like its fpv"),
    "float tpv": (_replace_tpv(lambda t: t.astype(np.float32)), "expected uint8"),
    "no trajectories group": (lambda f: f.__delitem__("trajectories"), "no trajectories group"),
}


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_a_damaged_dataset_is_one_line(tiny_dataset: Path, tmp_path: Path, case: str) -> None:
    damage, needle = DAMAGE[case]
    bad = tmp_path / "bad.h5"
    shutil.copy(tiny_dataset, bad)
    with h5py.File(bad, "r+") as f:
        damage(f)
    with pytest.raises(DatasetError, match=needle):
        open_dataset(bad)
    assert_refused(cli("train", "--data", bad, "--out", tmp_path / "run"))
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    ("args", "needle"),
    [(["--out", "/proc/tpil-x.h5"], "cannot write"), (["--size", "100000", "--out", "x.h5"], "--size")],
)
def test_collect_to_an_unwritable_place_or_an_absurd_size(
    tmp_path: Path, args: list[str], needle: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert_refused(cli("collect", "panda", "--trajectories", "1", *args), needle)


def _start_collect(out: Path) -> subprocess.Popen[str]:
    args = [*TPIL, "collect", "panda", "--trajectories", "40", "--views", "2", "--size", "16",
            "--workers", "1", "--quiet", "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while not list(out.parent.glob(f"{out.name}.tmp-*")):
        assert proc.poll() is None and time.time() < deadline, "collect ended before writing"
        time.sleep(0.05)
    return proc


def test_kill_9_leaves_only_a_temp_file_which_the_next_run_removes(tmp_path: Path) -> None:
    out = tmp_path / "d.h5"
    proc = _start_collect(out)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    left = list(tmp_path.glob("d.h5.tmp-*"))
    assert len(left) == 1 and not out.exists()  # nothing that looks complete
    r = tpil("collect", "panda", "--trajectories", "1", "--views", "1", "--size", "16", "--workers", "1",
             "--quiet", "--out", str(out))  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert out.exists() and not list(tmp_path.glob("d.h5.tmp-*"))  # the dead writer's temp file is gone


def test_sigterm_cleans_up_and_exits_143(tmp_path: Path) -> None:
    out = tmp_path / "d.h5"
    proc = _start_collect(out)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and "interrupted" in err and "Traceback" not in err, err
    assert not out.exists() and not list(tmp_path.glob("d.h5.tmp-*"))


def test_resume_to_fewer_steps_is_refused_and_changes_nothing(tiny_dataset: Path, tmp_path: Path) -> None:
    from tpil.errors import TpilError
    from tpil.train import TrainConfig, train

    cfg = TrainConfig(data=str(tiny_dataset), out=str(tmp_path / "r"), steps=4, k=4, xi=2, groups=1,
                      h_groups=1, h_views=2, width=4, ckpt_every=2)  # fmt: skip
    train(cfg, progress=False)
    before = (tmp_path / "r" / "config.json").read_text()
    import dataclasses

    with pytest.raises(TpilError, match="already trained 4 steps"):
        train(dataclasses.replace(cfg, steps=2), resume=True, progress=False)
    assert (tmp_path / "r" / "config.json").read_text() == before
    assert json.loads(before)["train"]["steps"] == 4


@pytest.mark.parametrize(
    ("damage", "name"),
    [("not json", "trainer.json"), ("", "trainer.safetensors"), (None, "trainer.json")],
    ids=["invalid json", "empty tensors", "missing"],
)
def test_resume_from_a_damaged_trainer_checkpoint_is_one_line(
    tiny_dataset: Path, tmp_path: Path, damage: str | None, name: str
) -> None:
    """--resume reads the optimiser and RNG state: a missing or damaged checkpoint names the run and says
    to train again, and leaves the run's files as they were."""
    import dataclasses

    from tpil.errors import TpilError
    from tpil.train import TrainConfig, train

    cfg = TrainConfig(data=str(tiny_dataset), out=str(tmp_path / "r"), steps=2, k=4, xi=2, groups=1,
                      h_groups=1, h_views=2, width=4, ckpt_every=2)  # fmt: skip
    train(cfg, progress=False)
    f = tmp_path / "r" / name
    f.unlink() if damage is None else f.write_text(damage)
    before = {p.name: p.read_bytes() for p in (tmp_path / "r").iterdir() if p.is_file()}
    with pytest.raises(TpilError, match="trainer checkpoint .* missing or damaged.*without --resume"):
        train(dataclasses.replace(cfg, steps=4), resume=True, progress=False)
    assert {p.name: p.read_bytes() for p in (tmp_path / "r").iterdir() if p.is_file()} == before


@pytest.fixture(scope="module")
def tiny_run(tiny_dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return train_tiny(tiny_dataset, tmp_path_factory.mktemp("faults") / "run")


def _width_32(c: dict) -> dict:  # type: ignore[type-arg]
    return {**c, "model": {**c["model"], "width": 32}}


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda c: [1], "not a tpil run config"),
        (lambda c: None, "not a tpil run config"),
        (_width_32, "weights do not fit the model"),
    ],  # fmt: skip
    ids=["a list", "null", "sizes unlike the weights"],
)
def test_a_damaged_run_config_is_one_line(
    tiny_run: Path, tmp_path: Path, edit: Callable, needle: str
) -> None:  # type: ignore[type-arg]
    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    config = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps(edit(config)))
    assert_refused(cli("evaluate", run, "--no-probes"), needle)


def test_weights_are_readable_by_others_and_runs_stay_with_their_env(tiny_run: Path, tmp_path: Path) -> None:
    import os

    assert os.stat(tiny_run / "model.safetensors").st_mode & 0o777 == 0o666 & ~_umask()
    from tpil.data.collect import CollectConfig, collect

    other = tmp_path / "bw.h5"
    collect(CollectConfig(env="blockworld", trajectories=2, views=2, size=32, out=str(other), workers=1,
                          env_kwargs={"max_steps": 6}), progress=False)  # fmt: skip
    assert_refused(cli("evaluate", tiny_run, "--data", other, "--no-probes"), "trained on tpil/PandaPick-v0")
    assert not list(tiny_run.glob("eval-*bw*.json"))


def _umask() -> int:
    import os

    m = os.umask(0)
    os.umask(m)
    return m


@pytest.mark.parametrize(
    "wait", [1.0, *(pytest.param(w, marks=pytest.mark.slow) for w in (0.1, 0.4, 2.0, 3.5))]
)
def test_ctrl_c_to_a_parallel_collect_stops_cleanly(tmp_path: Path, wait: float) -> None:
    """Ctrl-C in a terminal reaches the whole process group: the workers ignore it, the parent unwinds.
    The hang seen once in 5 tries depended on the moment: 5 moments (4 of them slow), each must end."""
    import os

    out = tmp_path / "d.h5"
    args = [*TPIL, "collect", "panda", "--trajectories", "40", "--views", "2", "--size", "16",
            "--workers", "2", "--quiet", "--out", str(out)]  # fmt: skip
    proc = subprocess.Popen(
        args,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=default_sigint,
    )
    deadline = time.time() + 180
    while not list(tmp_path.glob("d.h5.tmp-*")):
        assert proc.poll() is None and time.time() < deadline
        time.sleep(0.05)
    time.sleep(wait)  # the workers are starting or recording
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=90)
    assert proc.returncode == 130 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists() and not list(tmp_path.glob("d.h5.tmp-*"))


def test_json_never_holds_nan(tmp_path: Path) -> None:
    from tpil import checkpoint as ckpt

    ckpt.write_json(
        tmp_path / "x.json", {"a": float("nan"), "b": [1.0, float("inf")], "c": np.float64("nan")}
    )
    assert json.loads((tmp_path / "x.json").read_text(), parse_constant=lambda c: pytest.fail(c)) == {
        "a": None, "b": [1.0, None], "c": None
    }  # fmt: skip


def _no_test_split(src: Path, dst: Path) -> Path:
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        for g in f["trajectories"].values():
            g.attrs["split"] = "train"
    return dst


# (argv with {data} {run} {tmp}, what the one line must say)
SMALL_CASES = [
    (["train", "--data", "{data}", "--out", "{tmp}/r", "--xi", "1000", "--quiet"], "--xi"),
    (["train", "--data", "{data}", "--out", "{tmp}/r", "--margin", "nan", "--quiet"], "--margin"),
    (["train", "--data", "{data}", "--out", "{tmp}/r", "--seed", "-1", "--quiet"], "--seed"),
    (["collect", "panda", "--seed", "-1", "--out", "{tmp}/d.h5"], "--seed"),
    (["imitate", "{run}", "--vec", "bogus", "--out", "{tmp}/im"], "--vec"),
    (["export-video", "{data}", "--traj", "traj_0000", "--fps", "-1", "--out", "{tmp}/v.gif"], "--fps"),
    (["reproduce", "--table", "1", "--set", "h_groups=two", "--data", "{data}", "--out", "{tmp}/t"], "int"),
    (["reproduce", "--table", "3", "--data", "{tmp}/train-only.h5", "--out", "{tmp}/t3"], "test split"),
]  # fmt: skip


@pytest.mark.parametrize(("args", "needle"), SMALL_CASES, ids=[f"{a[0]} {n}" for a, n in SMALL_CASES])
def test_small_bad_inputs_are_one_line(
    tiny_dataset: Path, tiny_run: Path, tmp_path: Path, args: list[str], needle: str
) -> None:
    _no_test_split(tiny_dataset, tmp_path / "train-only.h5")
    before = snapshot(tmp_path)
    r = cli(*[a.format(data=tiny_dataset, run=tiny_run, tmp=tmp_path) for a in args])
    assert_refused(r, needle)
    assert snapshot(tmp_path) == before


def test_a_run_moved_with_its_data_is_evaluated_from_another_cwd(
    tiny_dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """config.json keeps the dataset's path from the run: move both, delete the original, cd elsewhere."""
    first = tmp_path / "first"
    (first / "data").mkdir(parents=True)
    shutil.copy(tiny_dataset, first / "data" / "d.h5")
    train_tiny(first / "data" / "d.h5", first / "runs" / "r")
    shutil.move(first, tmp_path / "moved")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    r = cli("evaluate", tmp_path / "moved" / "runs" / "r", "--no-probes")
    assert r.code == 0 and "alignment" in r.out, r.err
    assert (tmp_path / "moved" / "runs" / "r" / "eval.json").exists() and not list(elsewhere.iterdir())
