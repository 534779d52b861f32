"""--overwrite replaces only tpil's own outputs, never a command's input, and only after every check."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from cli_harness import cli

from tpil.errors import TpilError
from tpil.outputs import MARKER, check_output_dir, prepare_output_dir


def test_helper_rules(tmp_path: Path) -> None:
    out = prepare_output_dir(tmp_path / "run", "train")
    assert (out / MARKER).is_file()
    (out / "w.bin").write_text("x")
    with pytest.raises(TpilError, match="--overwrite"):
        check_output_dir(out, "train")
    prepare_output_dir(out, "train", overwrite=True)  # marked, same kind: replaced
    assert not (out / "w.bin").exists() and (out / MARKER).is_file()
    (out / "w.bin").write_text("x")
    with pytest.raises(TpilError, match="not written by tpil imitate"):
        prepare_output_dir(out, "imitate", overwrite=True)  # another kind's output
    assert (out / "w.bin").exists()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    with pytest.raises(TpilError, match="not written by tpil"):
        prepare_output_dir(mine, "train", overwrite=True)
    assert (mine / "notes.txt").read_text() == "keep"
    with pytest.raises(TpilError, match="an input of this command"):
        prepare_output_dir(out, "train", inputs=[out / "w.bin"], overwrite=True)
    with pytest.raises(TpilError, match="an input of this command"):
        prepare_output_dir(out, "train", inputs=[out], overwrite=True)
    assert (out / "w.bin").exists()
    with pytest.raises(TpilError, match="is a file"):
        check_output_dir(out / "w.bin", "train")


def test_train_never_deletes_its_dataset_or_a_run_on_a_bad_flag(tiny_dataset: Path, tmp_path: Path) -> None:
    d = tmp_path / "d"
    d.mkdir()
    data = d / "x.h5"
    shutil.copy(tiny_dataset, data)
    base = ["train", "--data", str(data), "--steps", "1", "--k", "4", "--xi", "2", "--groups", "1"]
    base += ["--v-dim", "0", "--width", "4", "--quiet"]
    r = cli(*base, "--out", str(d), "--overwrite")  # the real command line once
    assert r.code == 2 and "an input of this command" in r.err, r.err
    # the rest in this process (tests/cli_harness.py: the same main, no interpreter start a case)
    assert data.exists()
    run = tmp_path / "run"
    assert cli(*base, "--out", str(run)).code == 0
    weights = (run / "model.safetensors").read_bytes()
    for bad in (["--threads", "-1"], ["--lr", "nan"], ["--width", "0"], ["--eval-every", "0"]):
        q = cli(*base, "--out", str(run), "--overwrite", *bad)
        assert q.code == 2 and bad[0] in q.err and "Traceback" not in q.err, q.err
        assert (run / "model.safetensors").read_bytes() == weights
    q = cli(*base, "--out", str(data))
    assert q.code == 2 and "is a file" in q.err


def test_imitate_never_deletes_the_run(tiny_dataset: Path, tmp_path: Path) -> None:
    from tpil.train import TrainConfig, train

    run = tmp_path / "rep"
    train(
        TrainConfig(
            data=str(tiny_dataset), out=str(run), steps=1, k=4, xi=2, groups=1, h_groups=1, h_views=2, width=4
        ),
        progress=False,
    )
    before = sorted(p.name for p in run.iterdir())
    r = cli("imitate", str(run), "--out", str(run), "--overwrite", "--steps", "8", "--vec", "dummy")
    assert r.code == 2 and "an input of this command" in r.err, r.err
    assert sorted(p.name for p in run.iterdir()) == before
    r = cli("imitate", str(run), "--out", str(tmp_path), "--overwrite", "--steps", "8")
    assert r.code == 2 and "an input of this command" in r.err
    r = cli("imitate", str(run), "--eval-episodes", "0", "--out", str(tmp_path / "im"))
    assert r.code == 2 and "--eval-episodes" in r.err and not (tmp_path / "im").exists()


def test_collect_overwrite_only_replaces_a_tpil_dataset(tmp_path: Path) -> None:
    foreign = tmp_path / "x.h5"
    foreign.write_text("not mine to delete")
    r = cli("collect", "panda", "--trajectories", "1", "--views", "1", "--size", "16", "--out", str(foreign))
    assert r.code == 2 and "--overwrite" in r.err
    r = cli(
        "collect", "panda", "--trajectories", "1", "--views", "1", "--size", "16", "--out", str(foreign),
        "--overwrite",
    )  # fmt: skip
    assert r.code == 2 and "not a tpil dataset" in r.err
    assert foreign.read_text() == "not mine to delete"
