"""Smoke tests of each sub-command on a tiny budget, and every bad input: one line, exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from cli_harness import assert_refused, cli


def tpil(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tpil.cli", *args], capture_output=True, text=True, timeout=300
    )


def test_collect_info_export(tmp_path: Path) -> None:
    out = tmp_path / "d.h5"
    r = tpil("collect", "panda", "--trajectories", "2", "--views", "2", "--size", "24", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "2 train" not in r.stdout and "1 train / 1 test" in r.stdout
    assert out.exists() and not list(tmp_path.glob("*.tmp*"))
    r = tpil("info", str(out))
    assert r.returncode == 0 and "1 FPV + 2 TPV" in r.stdout and "expert success" in r.stdout
    for ext in ("gif", "mp4"):
        video = tmp_path / f"v.{ext}"
        r = tpil("export-video", str(out), "--traj", "traj_0001", "--out", str(video))
        assert r.returncode == 0, r.stderr
        assert video.stat().st_size > 1000


@pytest.mark.parametrize(
    "args,needle",
    [
        (["collect", "minecraft", "--out", "{tmp}/x.h5"], "unknown environment"),
        (["collect", "panda", "--views", "-1", "--out", "{tmp}/x.h5"], "--views"),
        (["collect", "panda", "--views", "10", "--out", "{tmp}/x.h5"], "--views"),
        (["collect", "panda", "--size", "8", "--out", "{tmp}/x.h5"], "--size"),
        (["collect", "panda", "--trajectories", "0", "--out", "{tmp}/x.h5"], "--trajectories"),
        (["collect", "panda", "--size", "abc", "--out", "{tmp}/x.h5"], "--size"),
        (["collect", "panda", "--out", "{tmp}/exists.h5"], "--overwrite"),
        (["info", "{tmp}/exists.h5"], "not an HDF5 file"),
        (["info", "{tmp}/missing.h5"], "no such file"),
        (["export-video", "{tmp}/exists.h5", "--traj", "traj_0000"], "not an HDF5 file"),
        (["collect", "blockworld", "--after-success", "x", "--out", "{tmp}/x.h5"], "--after-success"),
        (["reproduce", "--table", "1", "--set", "bogus=1", "--data", "{tmp}/exists.h5"], "'bogus'"),
        (["reproduce", "--table", "3", "--set", "shift", "--data", "{tmp}/exists.h5"], "KEY=VALUE"),
    ],
)
def test_bad_input_one_line_exit_2(tmp_path: Path, args: list[str], needle: str) -> None:
    """In this process (``tpil.cli.main``): the interpreter's own start is the next test's."""
    (tmp_path / "exists.h5").write_text("keep")
    before = sorted(p.name for p in tmp_path.iterdir())
    assert_refused(cli(*[a.format(tmp=tmp_path) for a in args]), needle)
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    assert (tmp_path / "exists.h5").read_text() == "keep"


def test_bad_input_from_the_installed_command_is_one_line_exit_2(tmp_path: Path) -> None:
    """The same promise through a real interpreter (``python -m tpil.cli``): its hooks and its exit code."""
    r = subprocess.run([sys.executable, "-m", "tpil.cli", "imitate", "r", "--gamma", "2"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=300)  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "--gamma" in r.stderr and "Traceback" not in r.stderr
    assert not list(tmp_path.iterdir())  # nothing written


def test_export_video_unknown_trajectory(tiny_dataset: Path, tmp_path: Path) -> None:
    r = tpil("export-video", str(tiny_dataset), "--traj", "nope", "--out", str(tmp_path / "v.gif"))
    assert r.returncode == 2 and "no trajectory named 'nope'" in r.stderr
    r = tpil("export-video", str(tiny_dataset), "--traj", "traj_0000", "--out", str(tmp_path / "v.avi"))
    assert r.returncode == 2 and "--out" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_demo_runs_the_pipeline(tmp_path: Path) -> None:
    r = tpil(
        "demo",
        "--out",
        str(tmp_path / "demo.h5"),
        "--runs",
        str(tmp_path / "runs"),
        "--trajectories",
        "5",
        "--steps",
        "2",
        "--ppo-steps",
        "64",
        "--episodes",
        "4",
        "--check-episodes",
        "2",
    )
    assert r.returncode == 0, r.stderr[-2000:]
    for needle in (
        "[demo 1/5]",
        "reward check (ordered, 2 episodes each)",
        "; gate xi_r 0.",
        "expert success",
        "dual-ae-v8",
        "tcn-multi",
        "random policy",
        "ours (third-person",
    ):
        assert needle in r.stdout
    assert (tmp_path / "runs" / "imitate-tpv" / "imitate.json").exists()
    assert "training dual-ae-v8 for 2 steps" in r.stdout  # 5 trajectories: not the kept one's data
    # nor its demonstration: the test split of 5 has no traj_0021, so the demo says what it imitates instead
    demo_traj = json.loads((tmp_path / "runs" / "imitate-tpv" / "imitate.json").read_text())["demo_traj"]
    assert f"has no test trajectory traj_0021: imitating {demo_traj}" in r.stdout and demo_traj != "traj_0021"
    seconds = json.loads((tmp_path / "runs" / "demo.json").read_text())["seconds"]
    assert set(seconds) == {"collect", "representations", "imitation", "random policy", "figures and report"}
    assert "done in " in r.stdout and all(s > 0 for s in seconds.values())
    report = tmp_path / "runs" / "report.html"
    assert f"report: {report}" in r.stdout and "success ours" in r.stdout
    page = report.read_text()
    assert "Demo: headline numbers" in page and "random policy: success" in page
    assert page.count("data:image/png;base64,") >= 5  # view strip, t-SNE, permutations, alignment, imitation
