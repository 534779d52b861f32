"""Hostile inputs, every reading command: each damaged dataset and each damaged run directory is refused
with one line naming the file and what is wrong, exit code 2, no traceback, and nothing written.

The CLI is called in-process (``cli_harness.cli``): the matrix is 12 datasets x 7 commands plus 6 run
directories x 3 commands, a fraction of a second each."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
from cli_harness import assert_refused, cli, point_run_at, snapshot, train_tiny

Damage = Callable[[Path], None]


def _h5(edit: Callable[[h5py.File], None]) -> Damage:
    def go(p: Path) -> None:
        with h5py.File(p, "r+") as f:
            edit(f)

    return go


def _first(f: h5py.File) -> h5py.Group:
    return f["trajectories"][sorted(f["trajectories"])[0]]


def _replace(key: str, fn: Callable[[np.ndarray], np.ndarray]) -> Damage:
    def edit(f: h5py.File) -> None:
        g = _first(f)
        new = fn(g[key][()])
        del g[key]
        g[key] = new

    return _h5(edit)


def _foreign(p: Path) -> None:
    p.unlink()
    with h5py.File(p, "w") as f:
        f["x"] = np.arange(3)


def _nan_actions(a: np.ndarray) -> np.ndarray:
    a = a.astype(np.float32)
    a[len(a) // 2] = np.nan
    return a


def _empty_group(f: h5py.File) -> None:
    name = sorted(f["trajectories"])[0]
    del f["trajectories"][name]
    f["trajectories"].create_group(name).attrs["split"] = "train"


# name -> (damage applied to a copy of the tiny dataset, what the one line must say)
DATASETS: dict[str, tuple[Damage, str]] = {
    "empty file": (lambda p: p.write_bytes(b""), "is empty"),
    "text named .h5": (lambda p: p.write_text("frames,actions\n1,2\n"), "not an HDF5 file"),
    "foreign HDF5": (_foreign, "not a tpil dataset"),
    "truncated to half": (lambda p: p.write_bytes(p.read_bytes()[: p.stat().st_size // 2]), "truncated"),
    "no tpv": (_h5(lambda f: _first(f).__delitem__("tpv")), "has no 'tpv' array"),
    "empty trajectory group": (_h5(_empty_group), "has no 'fpv' array"),
    "views of different lengths": (_replace("tpv", lambda t: t[:, :-3]), "like its fpv"),
    "image shape unlike image_size": (_replace("fpv", lambda t: t[:, :16, :16]), "fpv has shape"),
    "float tpv": (_replace("tpv", lambda t: t.astype(np.float32)), "expected uint8"),
    "NaN actions": (_replace("actions", _nan_actions), "actions holds NaN"),
    "actions of another length": (_replace("actions", lambda a: a[:-2]), "actions has shape"),
    "bogus split": (_h5(lambda f: _first(f).attrs.__setitem__("split", "validation")), "attribute split"),
}

# command -> argv for a dataset ``bad``, the shared run, and a folder for outputs
COMMANDS: dict[str, Callable[[Path, Path, Path], list[str | Path]]] = {
    "info": lambda bad, run, tmp: ["info", bad],
    "train": lambda bad, run, tmp: ["train", "--data", bad, "--out", tmp / "new", "--steps", "1", "--quiet"],
    "evaluate": lambda bad, run, tmp: ["evaluate", run, "--data", bad, "--no-probes"],
    "figures": lambda bad, run, tmp: ["figures", run, "--data", bad, "--out", tmp / "figs"],
    "export": lambda bad, run, tmp: ["export", "ftpv", bad, tmp / "frames"],
    "export-video": lambda bad, run, tmp: [
        "export-video",
        bad,
        "--traj",
        "traj_0000",
        "--out",
        tmp / "v.gif",
    ],
    "imitate": lambda bad, run, tmp: ["imitate", run, "--steps", "8", "--vec", "dummy", "--quiet"],
}


@pytest.fixture(scope="module")
def good(tiny_dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(a copy of the tiny dataset, a one-step run trained on it); beside the run, ``wide``: another."""
    root = tmp_path_factory.mktemp("hostile")
    data = root / "tiny.h5"
    shutil.copy(tiny_dataset, data)
    train_tiny(data, root / "wide", width=8)
    return data, train_tiny(data, root / "run")


def _refused_leaving_nothing(argv: list[str | Path], watched: list[Path], *needles: str) -> None:
    before = [snapshot(w) for w in watched]
    assert_refused(cli(*argv), *needles)
    assert [snapshot(w) for w in watched] == before


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("case", sorted(DATASETS))
def test_a_hostile_dataset_is_refused_in_one_line(
    good: tuple[Path, Path], tmp_path: Path, case: str, command: str
) -> None:
    data, run = good
    damage, needle = DATASETS[case]
    bad = tmp_path / "bad.h5"
    shutil.copy(data, bad)
    damage(bad)
    if command == "imitate":  # imitate reads the dataset its run names
        run = tmp_path / "run"
        shutil.copytree(good[1], run)
        point_run_at(run, bad)
    argv = COMMANDS[command](bad, run, tmp_path)
    _refused_leaving_nothing(argv, [tmp_path, good[1]], str(bad), needle)


def _weights_of_width_8(run: Path, good_run: Path) -> None:
    shutil.copy(good_run.parent / "wide" / "model.safetensors", run / "model.safetensors")


def _config(text: str) -> Callable[[Path, Path], None]:
    return lambda run, good_run: (run / "config.json").write_text(text)


def _wrong_types(run: Path, good_run: Path) -> None:
    """A valid model section, but train and data sections that are not objects."""
    config = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps({**config, "train": [], "data": 1}))


def _truncate_weights(run: Path, good_run: Path) -> None:
    w = run / "model.safetensors"
    w.write_bytes(w.read_bytes()[: w.stat().st_size // 2])


# name -> (damage to a copy of the run (given the intact one), the file the line must name, what it must say)
RUNS: dict[str, tuple[Callable[[Path, Path], None], str, str]] = {
    "config.json missing": (lambda run, good_run: (run / "config.json").unlink(), "run", "config.json"),
    "config.json not JSON": (_config("{model: 1"), "config.json", "not valid JSON"),
    "config.json of wrong types": (_wrong_types, "config.json", "not a tpil run config"),
    "weights empty": (
        lambda run, good_run: (run / "model.safetensors").write_bytes(b""),
        "model.safetensors",
        "not a readable safetensors",
    ),  # fmt: skip
    "weights truncated": (_truncate_weights, "model.safetensors", "not a readable safetensors"),
    "weights of another model": (_weights_of_width_8, "model.safetensors", "weights do not fit"),
}
RUN_COMMANDS: dict[str, Callable[[Path, Path], list[str | Path]]] = {
    "evaluate": lambda run, tmp: ["evaluate", run, "--no-probes"],
    "figures": lambda run, tmp: ["figures", run, "--out", tmp / "figs"],
    "imitate": lambda run, tmp: ["imitate", run, "--steps", "8", "--vec", "dummy", "--quiet"],
}


@pytest.mark.parametrize("command", sorted(RUN_COMMANDS))
@pytest.mark.parametrize("case", sorted(RUNS))
def test_a_damaged_run_directory_is_refused_in_one_line(
    good: tuple[Path, Path], tmp_path: Path, case: str, command: str
) -> None:
    damage, names, needle = RUNS[case]
    run = tmp_path / "run"
    shutil.copytree(good[1], run)
    damage(run, good[1])
    where = run if names == "run" else run / names
    _refused_leaving_nothing(RUN_COMMANDS[command](run, tmp_path), [tmp_path], str(where), needle)
