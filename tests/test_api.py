"""The user-facing surface: ``import tpil`` registers the env ids without PyBullet, and
``tpil.load(run).embed(frames, view)`` gives the codes ``embed_frames`` gives."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tpil.errors import TpilError


def test_import_tpil_registers_the_ids_and_loads_no_pybullet() -> None:
    code = (
        "import sys, tpil, gymnasium as gym\n"
        "assert 'pybullet' not in sys.modules and 'torch' not in sys.modules, 'import tpil is not light'\n"
        "assert gym.spec('tpil/PandaPick-v0').entry_point == 'tpil.envs.panda:PandaPickEnv'\n"
        "env = gym.make('tpil/PandaPick-v0', image_size=32)\n"
        "obs, _ = env.reset(seed=0)\n"
        "assert 'pybullet' in sys.modules\n"
        "print(obs.shape, obs.dtype)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.splitlines()[-1] == "(32, 32, 3) uint8"


def test_load_embed_matches_embed_frames(tiny_dataset: Path, tmp_path: Path) -> None:
    import tpil
    from tpil.data.dataset import open_dataset
    from tpil.evaluate import embed_frames
    from tpil.models import load as load_model
    from tpil.train import TrainConfig, train

    run = tmp_path / "rep"
    train(TrainConfig(data=str(tiny_dataset), out=str(run), steps=2, k=4, xi=2, groups=1, h_groups=1,
                      h_views=2, width=4), progress=False)  # fmt: skip
    with open_dataset(tiny_dataset) as ds:
        traj = ds[ds.split_names("test")[0]]
        fpv, tpv = np.asarray(traj.fpv), np.asarray(traj.tpv[1])
    rep = tpil.load(run, device="cpu")
    model, _ = load_model(run)
    for frames, view in ((fpv, "fpv"), (tpv, "tpv")):
        h = rep.embed(frames, view)
        assert h.dtype == np.float32 and h.shape == (len(frames), 16)
        np.testing.assert_allclose(h, embed_frames(model, frames, view), atol=1e-6)
    np.testing.assert_allclose(rep.embed(fpv[3], "fpv"), rep.embed(fpv, "fpv")[3], atol=1e-6)  # one frame
    rep.batch = 5  # batching does not change the codes
    np.testing.assert_allclose(rep.embed(tpv, "tpv"), embed_frames(model, tpv, "tpv"), atol=1e-6)
    with pytest.raises(TpilError, match="view must be fpv or tpv"):
        rep.embed(fpv, "side")
    with pytest.raises(TpilError, match=r"frames must be uint8 \(N, 32, 32, 3\)"):
        rep.embed(fpv.astype(np.float32), "fpv")
    with pytest.raises(TpilError, match=r"frames must be uint8 \(N, 32, 32, 3\)"):
        rep.embed(fpv[:, :16], "fpv")
