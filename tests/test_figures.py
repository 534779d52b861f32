"""Every figure drawn on a tiny run, each checked for something about the picture that could be wrong."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tpil.data.dataset import open_dataset
from tpil.data.samplers import FrameStore
from tpil.evaluate import embed_frames
from tpil.metrics import alignment_error
from tpil.models import load
from tpil.train import TrainConfig, train
from tpil.viz.figures import FiguresConfig, make_figures

TINY = {"k": 4, "xi": 2, "groups": 2, "h_groups": 2, "h_views": 2, "width": 4, "eval_every": 5}


@pytest.fixture(scope="module")
def runs(tiny_dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("fig")
    out = {}
    for model, v in (("dual-ae", 8), ("tcn-multi", 0)):
        out[model] = root / model
        cfg = TrainConfig(data=str(tiny_dataset), out=str(out[model]), model=model, v_dim=v, steps=10, **TINY)
        train(cfg, progress=False)
    return out


def _png(path: str) -> np.ndarray:
    import matplotlib.image

    img = matplotlib.image.imread(path)
    assert img.ndim == 3 and img.std() > 0.01  # not blank
    return img


def test_representation_figures(runs: dict[str, Path], tiny_dataset: Path, tmp_path: Path) -> None:
    facts = make_figures(FiguresConfig(str(runs["dual-ae"]), str(tmp_path), compare=str(runs["tcn-multi"])))
    with open_dataset(tiny_dataset) as ds:
        store = FrameStore.load(ds, "test")
    n_frames = sum(len(f) * (1 + min(3, t.shape[0])) for f, t in zip(store.fpv, store.tpv, strict=True))
    assert facts["tsne"]["points"] == {"dual-ae": n_frames, "tcn-multi": n_frames}  # FPV + 3 TPVs, each model
    perm = facts["permutations"]
    assert perm["rows"] == 6  # 2 timesteps x 3 views
    assert (
        perm["mean_abs_diff_from_recon"]["v_swapped"] > 0
        and perm["mean_abs_diff_from_recon"]["h_swapped"] > 0
    )
    # the alignment picture marks each FPV frame's nearest TPV frame: the alignment error recomputed
    model, _ = load(runs["dual-ae"])
    h_f, h_t = embed_frames(model, store.fpv[0], "fpv"), embed_frames(model, store.tpv[0][0], "tpv")
    assert len(facts["alignment"]["nearest"]) == len(store.fpv[0])
    assert facts["alignment"]["alignment_error"] == pytest.approx(alignment_error(h_f, h_t))
    assert {"loss/total", "loss/tc", "eval/alignment_error"} <= set(facts["training_curves"]["curves"])
    for f in facts.values():
        _png(f["path"])
    tcn = make_figures(FiguresConfig(str(runs["tcn-multi"]), str(tmp_path / "tcn")))
    assert "permutations" not in tcn  # no viewpoint code to swap


def test_imitation_and_fig5_figures(runs: dict[str, Path], tmp_path: Path) -> None:
    from tpil.rl.config import ImitateConfig
    from tpil.rl.imitate import imitate

    out = tmp_path / "im"
    cfg = ImitateConfig(run=str(runs["dual-ae"]), steps=128, n_envs=2, vec="dummy", eval_every=64,
                        eval_episodes=2, final_episodes=2, n_steps=32, batch_size=64,
                        out=str(out), check_episodes=0)  # fmt: skip
    imitate(cfg, progress=False)
    facts = make_figures(FiguresConfig(str(out)))["imitation"]
    history = json.loads((out / "imitate.json").read_text())["history"]
    assert facts["curve_points"] == len(history) - 1 == 2  # evaluations at 64 and 128 steps
    assert facts["demo_frames_shown"] == 8 and 1 <= facts["episode_steps"] <= 40
    _png(facts["path"])
    res = tmp_path / "res"
    res.mkdir()
    points = [
        {"train_trajectories": n, "success_mean": s, "success_per_seed": [s]}
        for n, s in ((8, 0.2), (16, 0.5))
    ]
    (res / "fig5.json").write_text(json.dumps({"table": "fig5", "points": points}))
    _png(make_figures(FiguresConfig(str(res)))["fig5"]["path"])


@pytest.mark.parametrize("case", ["not-a-run", "bad-out"])
def test_figures_bad_input(runs: dict[str, Path], tmp_path: Path, case: str) -> None:
    if case == "not-a-run":
        args = [str(tmp_path)]
    else:
        (tmp_path / "file").write_text("")
        args = [str(runs["dual-ae"]), "--out", str(tmp_path / "file" / "sub")]
    r = subprocess.run([sys.executable, "-m", "tpil.cli", "figures", *args], capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, (
        r.stderr
    )
