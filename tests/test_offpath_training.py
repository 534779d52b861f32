"""Training off the expert's path: ``tpil collect --off-path`` (siblings of each train trajectory, the hand
displaced or wandering and recovering) and ``tpil train --hard-negatives`` (a sibling's frame at the same
timestep as a negative where the states differ)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from tpil.data.collect import CollectConfig, collect
from tpil.data.dataset import open_dataset
from tpil.data.samplers import FrameStore, MultiViewSampler
from tpil.data.siblings import off_path_variant
from tpil.errors import DatasetError


@pytest.fixture(scope="module")
def off_path_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("off") / "off.h5"
    collect(CollectConfig(trajectories=3, views=2, size=16, out=str(out), workers=1, test_fraction=0.34,
                          off_path=2), progress=False)  # fmt: skip
    return out


def test_off_path_variants_are_seeded_and_in_their_ranges() -> None:
    assert off_path_variant(7, 1) == off_path_variant(7, 1) != off_path_variant(8, 1)
    for seed in range(30):
        d, w = off_path_variant(seed, 1), off_path_variant(seed, 2)
        assert d["variant"] == "displaced" and d["recover_after"] is None
        assert w["variant"] == "wander" and 5 <= w["recover_after"] <= 15
        assert 0.02 <= np.hypot(*d["offset"][:2]) <= 0.10 and 0.04 <= np.hypot(*w["offset"][:2]) <= 0.10
        assert 0.0 <= d["offset"][2] <= 0.03  # never into the table


def test_siblings_replay_the_train_episodes_off_the_path(off_path_data: Path) -> None:
    with open_dataset(off_path_data) as ds:
        test, train = ds.split_names("test"), ds.split_names("train")
        assert len(test) == 1 and not any("_off" in n for n in test)  # the test split stays the expert's
        experts = [n for n in train if "_off" not in n]
        assert sorted(train) == sorted(experts + [f"{n}_off{k}" for n in experts for k in (1, 2)])
        for n in experts:
            clean, shifted, wander = ds[n], ds[f"{n}_off1"], ds[f"{n}_off2"]
            assert shifted.attrs["seed"] == wander.attrs["seed"] == clean.attrs["seed"]
            assert shifted.attrs["sibling"] == wander.attrs["sibling"] == n
            assert shifted.attrs["variant"] == "displaced" and wander.attrs["variant"] == "wander"
            # the same scene: the cube starts where the expert's did
            np.testing.assert_allclose(shifted.state("object_position")[0], clean.state("object_position")[0])
            # displaced: the hand ends its lift beside the expert's by the offset (the cube stays down)
            off = np.asarray(shifted.attrs["offset"])
            gap = shifted.state("ee_position")[-1, :2] - clean.state("ee_position")[-1, :2]
            assert np.linalg.norm(gap - off[:2]) < 0.01 and not shifted.success
            # wander: off the path for a while, then back to the task
            path = clean.state("ee_position")
            away = np.linalg.norm(wander.state("ee_position")[:, None] - path[None], axis=2).min(axis=1)
            assert away.max() > 0.02 and wander.success and clean.success


def test_off_path_is_refused_for_an_env_that_cannot_place_its_hand(tmp_path: Path) -> None:
    from cli_harness import cli

    out = str(tmp_path / "b.h5")
    r = cli("collect", "blockworld", "--trajectories", "2", "--off-path", "1", "--out", out)
    assert r.code == 2 and "--off-path" in r.err and len(r.err.strip().splitlines()) == 1
    assert not list(tmp_path.iterdir())


def _store() -> FrameStore:
    """Trajectory 0 and its sibling 1 (hand 0, 1, 2, ... cm apart at steps 0, 1, 2, ...; every frame
    of both the same grey ramp, so a moved frame shows its offset); trajectory 2 has no sibling."""
    t, ramp = 8, np.arange(16, dtype=np.uint8)[None, :, None, None] * np.ones((1, 1, 16, 3), np.uint8) * 10
    frames = [np.repeat(ramp + i, t, axis=0) for i in range(3)]  # (T, 16, 16, 3), trajectory i + i
    tpv = [np.stack([f, f + 100]) for f in frames]  # two views
    hand = [np.zeros((t, 6)), np.zeros((t, 6)), np.zeros((t, 6))]
    hand[1][:, 0] = np.arange(t) * 0.01
    return FrameStore(["a", "a_off1", "b"], frames, tpv, [[1], [0], []], hand)


def test_hard_negatives_are_the_siblings_frames_where_the_states_differ() -> None:
    store = _store()
    s = MultiViewSampler(store, groups=6, k=4, xi=2, hard=True, hard_min=0.03, seed=1)
    b = s.sample()
    assert b.hard_fpv is not None and b.hard_tpv is not None and b.hard_mask is not None
    for j, i in enumerate(b.traj):
        if i == 2:  # no sibling: nothing counts
            assert not b.hard_mask[j].any()
            continue
        other = 1 - i
        np.testing.assert_array_equal(b.hard_fpv[j], store.fpv[other][b.t[j]])
        np.testing.assert_array_equal(b.hard_tpv[j], store.tpv[other][b.view[j], b.t[j]])
        np.testing.assert_array_equal(b.hard_mask[j], b.t[j] * 0.01 >= 0.03 - 1e-12)  # 3 cm from step 3
    assert set(b.traj.tolist()) >= {0, 1} and b.hard_mask.any()
    plain = MultiViewSampler(store, groups=6, k=4, xi=2, seed=1).sample()
    np.testing.assert_array_equal(plain.fpv, b.fpv)  # the same draws before the siblings'
    assert plain.hard_mask is None


def test_a_groups_sibling_frames_move_with_it() -> None:
    b = MultiViewSampler(_store(), groups=8, k=4, xi=2, hard=True, shift=3, seed=2).sample()
    assert b.hard_fpv is not None
    for j, i in enumerate(b.traj):
        if i == 2:
            continue
        # sibling frame = own frame + (other - own) grey levels before the shift: the same offset moved both
        assert np.all(b.hard_fpv[j].astype(int) - b.fpv[j] == 1 - 2 * int(i))
    unshifted = MultiViewSampler(_store(), groups=8, k=4, xi=2, hard=True, seed=2).sample()
    assert unshifted.hard_fpv is not None and not np.array_equal(unshifted.fpv, b.fpv)  # it did move


def test_hard_negatives_need_siblings() -> None:
    store = _store()
    store.siblings = [[], [], []]
    with pytest.raises(DatasetError, match="--off-path"):
        MultiViewSampler(store, groups=2, k=4, xi=2, hard=True)


def test_a_hard_negative_enters_l_tc_only_where_it_counts(off_path_data: Path) -> None:
    from tpil.models.registry import build
    from tpil.train.config import TrainConfig
    from tpil.train.objectives import dual_ae_objective

    with open_dataset(off_path_data) as ds:
        store = FrameStore.load(ds, "train")
    cfg = TrainConfig(data=str(off_path_data), out="x", k=4, groups=4, h_groups=2, h_views=2,
                      hard_negatives=True, precision="fp32")  # fmt: skip
    torch.manual_seed(0)
    model = build(cfg.model_spec(16)).eval()
    b = MultiViewSampler(store, groups=4, k=4, xi=2, h_groups=2, h_views=2, hard=True, seed=0).sample()
    assert b.hard_mask is not None and b.hard_mask.any()

    def tc(batch: object) -> tuple[float, float]:
        _, m = dual_ae_objective(model, batch, cfg, torch.Generator().manual_seed(0))  # type: ignore[arg-type]
        return m["loss/tc_fpv"], m["loss/tc_tpv"]

    from dataclasses import replace

    none = replace(b, hard_mask=np.zeros_like(b.hard_mask))
    without = replace(b, hard_fpv=None, hard_tpv=None, hard_mask=None)
    np.testing.assert_allclose(tc(none), tc(without), rtol=1e-6)  # masked out: no change at all
    assert all(a > c for a, c in zip(tc(b), tc(without), strict=True))  # counted: one more term in the sum


def test_hard_negatives_on_data_without_siblings_are_refused_before_anything_is_written(
    tiny_dataset: Path, tmp_path: Path
) -> None:
    from cli_harness import cli

    out = tmp_path / "run"
    r = cli("train", "--data", str(tiny_dataset), "--out", str(out), "--steps", "2", "--hard-negatives")
    assert r.code == 2 and str(tiny_dataset) in r.err and "--off-path" in r.err
    assert len(r.err.strip().splitlines()) == 1 and not out.exists()
