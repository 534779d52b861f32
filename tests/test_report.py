"""The HTML report: what it holds, its bad input, and (where Chromium is installed: `make test-browser`)
a real browser that loads every image and draws a page that is not blank."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tpil.report import ReportConfig, build_report


def results(tmp: Path, tiny_dataset: Path) -> Path:
    res = tmp / "results"
    (res / "figures").mkdir(parents=True)
    probe = {"decay_spearman": {"mean": -0.6125}, "decay_ceiling": {"mean": -0.8321},
             "false_match_rate": {"mean": 0.1343}}  # fmt: skip
    rows = [{"row": "ours 8-d v", "alignment_error_mean": 0.1, "alignment_error_std": 0.01,
             "per_seed": [0.09, 0.11], "paper": 0.155, "off_path": probe},
            {"row": "ours 0-d v", "alignment_error_mean": 0.2, "alignment_error_std": 0.01,
             "per_seed": [0.19, 0.21], "paper": 0.2}]  # fmt: skip
    (res / "table1.json").write_text(json.dumps({"table": "1", "env": "panda", "data": str(tiny_dataset),
                                                 "steps": 10, "seeds": [0, 1], "rows": rows}))  # fmt: skip
    points = [{"train_trajectories": 8, "success_mean": 0.5, "success_per_run": [0.25, 0.75]}]  # as now
    (res / "fig5.json").write_text(json.dumps({"table": "fig5", "points": points}))
    from tpil.viz.common import pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    save_figure(fig, res / "figures" / "line.png")
    return res


def test_report_holds_the_tables_figures_and_dataset(tiny_dataset: Path, tmp_path: Path) -> None:
    res = results(tmp_path, tiny_dataset)
    r = build_report(ReportConfig(str(res)))
    page = Path(r["path"]).read_text()
    assert r["sections"] == ["dataset", "table1", "fig5"]
    assert r["images"] == 2 == page.count("data:image/png;base64,")  # the view strip and the figure
    assert "0.1000 ± 0.0100" in page and "0.1550" in page and "0.0900, 0.1100" in page  # ours, paper, seeds
    assert "tpil reproduce --table 1 --env panda --steps 10 --seeds 0,1" in page
    assert "false matches" in page and "-0.613" in page and "-0.832" in page and "0.134" in page  # off path
    assert "http://" not in page and "https://" not in page  # self-contained


def test_report_shows_a_superseded_fig5_after_todays(tiny_dataset: Path, tmp_path: Path) -> None:
    res = results(tmp_path, tiny_dataset)
    old = [{"train_trajectories": 8, "success_mean": 0.0, "success_per_seed": [0.0]}]
    kept = {"table": "fig5", "reward": "progress", "points": old}
    (res / "fig5-progress.json").write_text(json.dumps(kept))
    r = build_report(ReportConfig(str(res)))
    page = Path(r["path"]).read_text()
    assert r["sections"] == ["dataset", "table1", "fig5", "fig5-progress"]
    today = page.index("Fig. 5: success against training trajectories</h2>")
    assert "0.25, 0.75" in page  # today's record, one run a demonstration
    assert today < page.index("trajectories (superseded: the progress reward of its time)</h2>")


def test_report_bad_input(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    for args in (["report", str(tmp_path / "empty")], ["report", str(tmp_path / "missing")]):
        r = subprocess.run([sys.executable, "-m", "tpil.cli", *args], capture_output=True, text=True)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert "tpil reproduce" in r.stderr  # says how to make what is missing
    assert not (tmp_path / "empty" / "report.html").exists()


def test_report_in_a_real_browser(tiny_dataset: Path, tmp_path: Path) -> None:
    browser = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if browser is None:
        pytest.skip("no Chromium here: `make test-browser` installs it and runs this test")
    r = build_report(ReportConfig(str(results(tmp_path, tiny_dataset))))
    url = Path(r["path"]).resolve().as_uri()
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=5000"]
    dom = subprocess.run(
        [browser, *flags, "--dump-dom", url], capture_output=True, text=True, timeout=120
    ).stdout
    assert f'data-images-loaded="{r["images"]}/{r["images"]}"' in dom  # every image decoded
    shot = tmp_path / "shot.png"
    args = [browser, *flags, "--window-size=1000,1400", f"--screenshot={shot}", url]
    subprocess.run(args, capture_output=True, timeout=120, check=True)
    import matplotlib.image

    img = matplotlib.image.imread(shot)
    assert img.shape[:2] == (1400, 1000) and float(np.std(img[..., :3])) > 0.05  # a page, not a blank one
