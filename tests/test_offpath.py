"""The off-path probe (``tpil evaluate --off-path``): the replay is the dataset's own episode, the gate is
the one imitation calibrates, and the figures come out of the frames it says."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tpil.offpath import DISPLACEMENTS_CM, _rollout, displaced_expert, time_indexed_gate


def test_the_gate_by_hand() -> None:
    demo = np.array([[1.0, 0.0], [0.0, 1.0]])
    # a run of 3 steps: cosines with demo[0], demo[1], demo[1] (past the end) are 1, 0 and 0.6
    other = np.array([[2.0, 0.0], [1.0, 0.0], [0.8, 0.6]])
    assert time_indexed_gate(demo, [other], 0.5) == 0.6
    assert time_indexed_gate(demo, [other], 0.0) == 0.0


def test_an_undisplaced_replay_is_the_datasets_own_episode(tiny_dataset: Path) -> None:
    from tpil.data.dataset import open_dataset
    from tpil.envs import make

    with open_dataset(tiny_dataset) as ds:
        t = ds[ds.split_names("test")[0]]
        fpv, seed, kwargs = np.asarray(t.fpv), int(t.attrs["seed"]), ds.config["env_kwargs"]
        t_ee = t.state("ee_position")
    env = make("tpil/PandaPick-v0", image_size=32, **kwargs).unwrapped
    try:
        frames, path, _ = _rollout(env, displaced_expert(env, np.zeros(2)), seed, len(fpv) - 1)
        np.testing.assert_array_equal(frames, fpv)  # same seed, same expert: the same frames
        np.testing.assert_allclose(path[:, :3], t_ee)  # and the same hand positions as recorded
        moved, where, done = _rollout(env, displaced_expert(env, np.array([0.04, 0.0])), seed, len(fpv) - 1)
        assert not done  # 4 cm beside the cube: never grasped
        assert moved.shape == fpv.shape and not np.array_equal(moved[5:], fpv[5:])
        # the hand starts on the path and ends its lift 4 cm beside it
        assert np.linalg.norm(where[0] - path[0]) < 1e-9
        np.testing.assert_allclose(where[-1, :2] - path[-1, :2], [0.04, 0.0], atol=0.01)
    finally:
        env.close()


@pytest.mark.slow
def test_evaluate_off_path_reports_decay_and_false_matches(tmp_path: Path) -> None:
    import json

    from cli_harness import cli, train_tiny

    from tpil.data.collect import CollectConfig, collect
    from tpil.data.dataset import open_dataset

    data = tmp_path / "d.h5"
    collect(CollectConfig(trajectories=5, views=2, size=32, out=str(data), workers=1, test_fraction=0.4,
                          env_kwargs={"max_steps": 10}), progress=False)  # fmt: skip
    run = train_tiny(data, tmp_path / "rep")
    r = cli("evaluate", str(run), "--off-path", "--no-probes")
    assert r.code == 0, r.err
    p = json.loads((run / "eval.json").read_text())["off_path"]
    with open_dataset(data) as ds:
        lengths = [ds[n].length for n in ds.split_names("test")]
    assert p["trajectories"] == len(lengths) == 2 and p["displacements_cm"] == list(DISPLACEMENTS_CM)
    assert p["frames"] == len(DISPLACEMENTS_CM) * sum(lengths)  # every displaced frame, the reset one too
    assert list(p["best_cosine_by_displacement"]) == ["1", "2", "4", "8"]
    assert f"{p['decay_spearman']:.3f}" in r.out and f"{p['false_match_rate']:.3f}" in r.out
    assert -1.0 <= p["decay_ceiling"] < 0.0 and f"{p['decay_ceiling']:.3f}" in r.out
