"""Same seed, same bytes: collect with 1 and 2 workers and on a rerun, train twice, imitate twice."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
from cli_harness import train_tiny
from safetensors.numpy import load_file

from tpil.data.collect import CollectConfig, collect


def arrays(path: Path) -> dict[str, np.ndarray]:
    """Every array of a dataset file, by its HDF5 path."""
    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        f.visititems(
            lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None
        )
    return out


def test_collect_gives_the_same_arrays_with_1_or_2_workers_and_on_a_rerun(tmp_path: Path) -> None:
    def run(name: str, workers: int) -> dict[str, np.ndarray]:
        cfg = CollectConfig(trajectories=3, views=2, size=16, out=str(tmp_path / name), workers=workers,
                            env_kwargs={"max_steps": 8})  # fmt: skip
        collect(cfg, progress=False)
        return arrays(tmp_path / name)

    one, two, again = run("w1.h5", 1), run("w2.h5", 2), run("w1-again.h5", 1)
    assert len(one) >= 3 * 3 and {k for k in one if k.endswith("/fpv")}  # fpv, tpv, actions per trajectory
    for other in (two, again):
        assert other.keys() == one.keys()
        for k in one:
            np.testing.assert_array_equal(other[k], one[k], err_msg=k)


def test_train_with_the_same_seed_gives_the_same_losses_and_weights(
    tiny_dataset: Path, tmp_path: Path
) -> None:
    runs = [train_tiny(tiny_dataset, tmp_path / f"r{i}", steps=4, threads=1) for i in range(2)]
    losses = [json.loads((r / "train_summary.json").read_text())["loss_history"] for r in runs]
    assert len(losses[0]) == 4 and losses[0] == losses[1]
    w = [load_file(str(r / "model.safetensors")) for r in runs]
    assert w[0].keys() == w[1].keys() and all((w[0][k] == w[1][k]).all() for k in w[0])
    other = train_tiny(tiny_dataset, tmp_path / "seed1", steps=4, threads=1, seed=1)
    assert json.loads((other / "train_summary.json").read_text())["loss_history"] != losses[0]


def test_imitate_with_the_same_seed_gives_the_same_evaluation(tiny_dataset: Path, tmp_path: Path) -> None:
    from tpil.rl.config import ImitateConfig
    from tpil.rl.imitate import imitate

    run = train_tiny(tiny_dataset, tmp_path / "run")
    results = []
    for i in range(2):
        cfg = ImitateConfig(run=str(run), out=str(tmp_path / f"im{i}"), steps=64, n_envs=2, vec="dummy",
                            eval_every=32, eval_episodes=2, final_episodes=4, n_steps=16, batch_size=16,
                            episode_length=8, check_episodes=0)  # fmt: skip
        r = imitate(cfg, progress=False)
        results.append(
            {k: v for k, v in r.items() if k not in ("train_seconds", "env_steps_per_s", "config")}
        )
    assert results[0] == results[1] and len(results[0]["history"]) == 3
    p = [load_file(str(tmp_path / f"im{i}" / "policy.safetensors")) for i in range(2)]
    assert all((p[0][k] == p[1][k]).all() for k in p[0])
