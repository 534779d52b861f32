"""``tpil reproduce --table demos``: the table's arithmetic on hand-made runs, resuming from its JSON, and
one tiny real run end to end (slow)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from scipy.stats import spearmanr

from tpil import checkpoint as ckpt
from tpil.errors import TpilError
from tpil.reproduce.command import ReproduceConfig
from tpil.reproduce.demos import summarise
from tpil.reproduce.markdown import format_demos_table


def _fake_run(folder: Path, slug: str, rep: str, ds: str, traj: str, success: float, last: float,
              auc: float, steps: int = 100, reward: str = "ordered",
              advance: str = "furthest") -> None:  # fmt: skip
    out = folder / f"{slug}-{ds}-{traj}-s0"
    out.mkdir(parents=True)
    check = {"ordered": auc > 0.9, "auc_success": auc, "gap_expert_30": 10 * auc, "expert_path_spearman": auc}
    res: dict[str, Any] = {
        "steps": steps, "demo_traj": traj, "success_rate": success, "continuous_reward_mean": 50.0,
        "best_step": 40, "train_seconds": 1.0,
        "config": {"run": f"results/demos/reps/{rep}-{ds}-50", "seed": 0, "reward": reward,
                   "advance": advance},
        "selections": {"best": {"success_rate": success}, "last": {"success_rate": last},
                       "learned-return": {"success_rate": last}},
        "reward_check": check,
    }  # fmt: skip
    ckpt.write_json(out / "imitate.json", res)


def test_the_table_by_hand(tmp_path: Path) -> None:
    folder = tmp_path / "demos"
    ours = {
        ("a", "traj_0001"): 0.9,
        ("a", "traj_0002"): 0.2,
        ("b", "traj_0003"): 0.6,
        ("b", "traj_0004"): 0.5,
    }
    tcn = {("a", "traj_0001"): 0.1, ("a", "traj_0002"): 0.2, ("b", "traj_0003"): 0.7, ("b", "traj_0004"): 0.0}
    aucs = {
        ("a", "traj_0001"): 0.99,
        ("a", "traj_0002"): 0.80,
        ("b", "traj_0003"): 0.95,
        ("b", "traj_0004"): 0.90,
    }
    for (ds, traj), s in ours.items():
        _fake_run(folder, "ours-tpv", "ours", ds, traj, s, s - 0.1, aucs[(ds, traj)])
        _fake_run(folder, "tcn-multi-tpv", "tcn-multi", ds, traj, tcn[(ds, traj)], 0.0, 0.5)
    _fake_run(
        folder, "ours-tpv", "ours", "a", "traj_0009", 1.0, 1.0, 1.0, steps=7
    )  # another budget: not counted
    _fake_run(
        folder, "ours-tpv", "ours", "b", "traj_0008", 1.0, 1.0, 1.0, reward="progress"
    )  # nor another reward
    _fake_run(
        folder, "ours-tpv", "ours", "b", "traj_0007", 1.0, 1.0, 1.0, advance="nearest"
    )  # nor the ordered reward under other rules than the default's
    cfg = ReproduceConfig(table="demos", data="a.h5", demo_data=("b.h5",), out=str(tmp_path), demos=2,
                          imitation_steps=50, ppo_steps=100, seeds=(0,))  # fmt: skip
    s = summarise(cfg, 0.0)
    rows = {r["slug"]: r for r in s["rows"]}
    r = rows["ours-tpv"]
    assert r["n"] == 4 and abs(r["success_mean"] - 0.55) < 1e-12 and abs(r["success_median"] - 0.55) < 1e-12
    assert r["at_least_half"] == 3  # 0.9, 0.6 and 0.5 reach 0.5; 0.2 does not
    assert abs(r["last_mean"] - 0.45) < 1e-12
    # beats TCN on traj_0001 and traj_0004, ties on traj_0002, loses on traj_0003
    assert r["paired"] == {"against": "tcn-multi-tpv", "n": 4, "wins": 2, "ties": 1}
    order = sorted(ours)
    want = spearmanr([aucs[k] for k in order], [ours[k] for k in order]).statistic
    assert (
        abs(r["check_spearman"]["auc_success"] - want) < 1e-12 and r["check_ordered"] == 2
    )  # AUC above 0.9: 0.99 and 0.95
    assert rows["tcn-multi-tpv"]["check_spearman"]["auc_success"] is None  # every AUC alike: no ranking
    text = format_demos_table(s)
    assert "| ours (third-person) | 4 | 0.55 | 0.55 | 3 of 4 | 0.45 | 0.45 | 2 of 4 |" in text
    # the table's JSON keeps every record: with the run folders gone it is rebuilt from it
    ckpt.write_json(tmp_path / "demos.json", s)
    for f in folder.glob("*/imitate.json"):
        f.unlink()
    again = summarise(cfg, 0.0)
    assert [x["demos"] for x in again["rows"]] == [x["demos"] for x in s["rows"]]


def test_bad_table_settings_are_refused() -> None:
    with pytest.raises(TpilError, match="--demos must be at least 1"):
        ReproduceConfig(table="demos", data="a.h5", demos=0)
    with pytest.raises(TpilError, match="--rows: unknown"):
        ReproduceConfig(table="demos", data="a.h5", rows=("ours-tpv-w64",))


@pytest.mark.slow
def test_demos_table_end_to_end(tiny_dataset: Path, tmp_path: Path) -> None:
    """Two tiny runs (ours third-person from the tiny set's one test trajectory), then --plan says so."""
    from tpil.reproduce.demos import reproduce_demos

    cfg = ReproduceConfig(table="demos", data=str(tiny_dataset), out=str(tmp_path), demos=1,
                          imitation_steps=2, ppo_steps=64, seeds=(0,), rows=("ours-tpv",), n_envs=2,
                          eval_episodes=2, final_episodes=2, check_episodes=2,
                          set=("k=4", "xi=2", "groups=1", "h_groups=1", "h_views=2", "width=4"))  # fmt: skip
    s = reproduce_demos(cfg)
    (row,) = s["rows"]
    assert row["slug"] == "ours-tpv" and row["n"] == 1 and row["demos"][0]["traj"] == "traj_0002"
    assert row["demos"][0]["reward_check"] is not None
    saved = json.loads((tmp_path / "demos.json").read_text())
    assert saved["rows"][0]["demos"] == row["demos"]
    r = subprocess.run(
        [sys.executable, "-m", "tpil.cli", "reproduce", "--table", "demos", "--data", str(tiny_dataset),
         "--demos", "1", "--imitation-steps", "2", "--ppo-steps", "64", "--rows", "ours-tpv",
         "--seeds", "0", "--out", str(tmp_path), "--plan"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0 and "table demos: 1 of 1 recorded; 0 to run" in r.stdout, r.stderr


def test_the_report_shows_the_demos_table(tmp_path: Path) -> None:
    from tpil.report import ReportConfig, build_report

    folder = tmp_path / "demos"
    for traj, s in (("traj_0001", 0.75), ("traj_0002", 0.25)):
        _fake_run(folder, "ours-tpv", "ours", "a", traj, s, s, 0.95)
    cfg = ReproduceConfig(table="demos", data="a.h5", out=str(tmp_path), demos=2, imitation_steps=50,
                          ppo_steps=100, seeds=(0,))  # fmt: skip
    ckpt.write_json(tmp_path / "demos.json", summarise(cfg, 0.0))
    r = build_report(ReportConfig(str(tmp_path)))
    page = Path(r["path"]).read_text()
    assert "demos" in r["sections"] and "Imitation from many demonstrations" in page
    assert "a/traj_0001 0.75, a/traj_0002 0.25" in page and "<td>1 of 2</td>" in page


def test_imitate_set_is_checked_and_refuses_what_the_table_sets() -> None:
    cfg = ReproduceConfig(table="demos", data="a.h5", imitate_set=("policy_width=256", "algo=sac"))
    assert cfg.imitate_overrides() == (("algo", "sac"), ("policy_width", 256))  # sorted, converted
    assert cfg.recipe_tag == "-algo=sac,policy_width=256"
    assert ReproduceConfig(table="demos", data="a.h5").recipe_tag == ""
    with pytest.raises(
        TpilError, match="--imitate-set: steps is set by the table itself \\(use --ppo-steps\\)"
    ):
        ReproduceConfig(table="demos", data="a.h5", imitate_set=("steps=5",))
    with pytest.raises(TpilError, match="--imitate-set: 'algoo' is not a field of ImitateConfig"):
        ReproduceConfig(table="demos", data="a.h5", imitate_set=("algoo=sac",))
    with pytest.raises(TpilError, match="--algo must be one of ppo, sac"):
        ReproduceConfig(table="demos", data="a.h5", imitate_set=("algo=td3",))
    with pytest.raises(TpilError, match="--imitate-set is for --table demos only"):
        ReproduceConfig(table="1", imitate_set=("algo=sac",))


def test_a_recipe_of_imitate_set_has_its_own_folder_and_shares_the_representations(
    tiny_dataset: Path, tmp_path: Path
) -> None:
    from tpil.reproduce.demos import reproduce_demos

    cfg = ReproduceConfig(table="demos", data=str(tiny_dataset), out=str(tmp_path), demos=1,
                          imitation_steps=2, ppo_steps=64, seeds=(0,), rows=("ours-tpv",), n_envs=2,
                          eval_episodes=2, final_episodes=2, check_episodes=2, vec="dummy",
                          imitate_set=("algo=sac", "learning_starts=16", "batch_size=16", "policy_width=8"),
                          set=("k=4", "xi=2", "groups=1", "h_groups=1", "h_views=2", "width=4"))  # fmt: skip
    s = reproduce_demos(cfg)
    assert s["recipe"]["algo"] == "sac" and s["recipe"]["reward"] == "ordered"
    tag = "demos-algo=sac,batch_size=16,learning_starts=16,policy_width=8"
    run = tmp_path / tag / "ours-tpv-tiny-traj_0002-s0"
    used = json.loads((run / "imitate.json").read_text())["config"]
    assert (
        used["algo"] == "sac"
        and used["learning_starts"] == 16
        and used["run"].startswith(str(tmp_path / "demos" / "reps"))
    )
    assert json.loads((tmp_path / f"{tag}.json").read_text())["rows"][0]["n"] == 1
    assert not (tmp_path / "demos.json").exists()  # the default recipe's table is untouched


@pytest.mark.slow
def test_a_kept_representation_is_reused_checked_and_its_data_collected_again(tmp_path: Path) -> None:
    """A representation in the results folder is used as it is when its fingerprint matches; a dataset
    it was not made from is refused in one line; a missing dataset is collected as the fingerprint says,
    with the same test trajectories."""
    from tpil.data.collect import CollectConfig, collect
    from tpil.data.dataset import open_dataset
    from tpil.reproduce.demos import _demonstrations, representation

    data = tmp_path / "d.h5"
    how = dict(trajectories=5, views=2, size=32, seed=3, workers=1, env_kwargs={"max_steps": 10})
    collect(CollectConfig(out=str(data), **how), progress=False)  # type: ignore[arg-type]
    small = ("k=4", "xi=2", "groups=1", "h_groups=1", "h_views=2", "width=4")
    cfg = ReproduceConfig(table="demos", data=str(data), out=str(tmp_path / "res"), demos=1,
                          imitation_steps=2, seeds=(0,), set=small)  # fmt: skip
    run = Path(representation(cfg, "ours", str(data)))
    fp = json.loads((run / "fingerprint.json").read_text())
    assert fp["data"]["seed"] == 3 and fp["data"]["trajectories"] == 5 and fp["train"]["width"] == 4
    stamp = (run / "model.safetensors").stat().st_mtime_ns
    assert representation(cfg, "ours", str(data)) == str(run)  # kept: not trained again
    assert (run / "model.safetensors").stat().st_mtime_ns == stamp
    # made before a train setting existed: taken while this table asks that setting's default ...
    old = {**fp, "train": {k: v for k, v in fp["train"].items() if k != "hard_min"}}
    (run / "fingerprint.json").write_text(json.dumps(old))
    assert representation(cfg, "ours", str(data)) == str(run)
    assert (run / "model.safetensors").stat().st_mtime_ns == stamp
    # ... and refused when it asks another value of it
    cfg_hard = ReproduceConfig(table="demos", data=str(data), out=str(tmp_path / "res"), demos=1,
                               imitation_steps=2, seeds=(0,), set=(*small, "hard_min=0.05"))  # fmt: skip
    with pytest.raises(TpilError, match=r"other settings than this table asks \(train hard_min: None there"):
        representation(cfg_hard, "ours", str(data))
    (run / "fingerprint.json").write_text(json.dumps(fp))
    with open_dataset(data) as ds:
        test = ds.split_names("test")
    data.unlink()
    assert _demonstrations(cfg) == [(str(data), test[0])]  # collected again from the fingerprint
    other = tmp_path / "other" / "d.h5"
    collect(CollectConfig(out=str(other), **{**how, "seed": 4}), progress=False)  # type: ignore[arg-type]
    cfg2 = ReproduceConfig(table="demos", data=str(other), out=str(tmp_path / "res"), demos=1,
                           imitation_steps=2, seeds=(0,), set=small)  # fmt: skip
    with pytest.raises(
        TpilError, match=r"made from other data than this table asks \(data seed: 3 there, 4 here\)"
    ):
        representation(cfg2, "ours", str(other))


def test_the_demo_takes_a_kept_representation_only_for_the_data_it_was_made_from(tmp_path: Path) -> None:
    from tpil.data.collect import CollectConfig, collect
    from tpil.demo import kept_representation
    from tpil.reproduce.fingerprints import FINGERPRINT, fingerprint
    from tpil.train import TrainConfig

    how = dict(trajectories=5, views=2, size=32, workers=1, env_kwargs={"max_steps": 8})
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    collect(CollectConfig(out=str(a), seed=0, **how), progress=False)  # type: ignore[arg-type]
    collect(CollectConfig(out=str(b), seed=1, **how), progress=False)  # type: ignore[arg-type]
    kept = tmp_path / "kept"
    kept.mkdir()
    (kept / "model.safetensors").write_bytes(b"")
    assert kept_representation(str(kept), str(a)) is None  # no fingerprint: not taken
    ckpt.write_json(kept / FINGERPRINT, fingerprint(str(a), TrainConfig(data=str(a), out=str(kept))))
    assert kept_representation(str(kept), str(a)) == str(kept)
    assert kept_representation(str(kept), str(b)) is None  # collected with another seed
    assert kept_representation("", str(a)) is None


def test_the_demo_uses_the_representations_shipped_with_the_package() -> None:
    """`tpil demo` outside the repository finds the kept representations (ours and multi-view TCN) in the
    installed package, made from the data the demo collects (30 Panda trajectories, seed 0), 1500 steps
    each, and its demonstration is in that data's test split."""
    from tpil.demo import KEPT, KEPT_TCN, DemoConfig

    for path, model in ((KEPT, "dual-ae"), (KEPT_TCN, "tcn-multi")):
        kept = Path(path)
        assert kept.is_absolute() and (kept / "model.safetensors").stat().st_size > 500_000
        fp = json.loads((kept / "fingerprint.json").read_text())
        data = fp["data"]
        assert (data["trajectories"], data["seed"], data["views"], data["size"]) == (30, 0, 9, 64)
        assert (fp["train"]["model"], fp["train"]["steps"]) == (model, 1500)
        assert DemoConfig().demo_traj in data["test"]
    assert DemoConfig().trajectories == 30


def test_a_fingerprint_names_off_path_siblings_only_where_a_dataset_has_them(tmp_path: Path) -> None:
    """Datasets made before ``--off-path`` existed and datasets made without siblings fingerprint alike, so a
    kept representation stays usable on a freshly collected dataset; one with siblings differs."""
    from tpil.data.collect import CollectConfig, collect
    from tpil.reproduce.fingerprints import fingerprint
    from tpil.train import TrainConfig

    how = dict(trajectories=3, views=2, size=16, workers=1, env_kwargs={"max_steps": 8})
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    collect(CollectConfig(out=str(a), **how), progress=False)  # type: ignore[arg-type]
    collect(CollectConfig(out=str(b), off_path=1, **how), progress=False)  # type: ignore[arg-type]
    fa = fingerprint(str(a), TrainConfig(data=str(a), out="x"))["data"]
    fb = fingerprint(str(b), TrainConfig(data=str(b), out="x"))["data"]
    assert "off_path" not in fa and fb["off_path"] == 1
    assert {k: v for k, v in fb.items() if k != "off_path"} == fa  # the same episodes, the same test split


def test_a_demos_runs_fingerprint_names_its_observation_where_it_is_not_the_papers() -> None:
    """The block world's policy sees h+proprio by default: a run made with h there is not today's recipe,
    and Panda's fingerprints (h) are what they were before the per-env default."""
    from tpil.reproduce.demos import _fingerprint, obs_of

    panda = _fingerprint(ReproduceConfig(table="demos", env="panda", data="-"))
    block = _fingerprint(ReproduceConfig(table="demos", env="blockworld", data="-"))
    paper = _fingerprint(ReproduceConfig(table="demos", env="blockworld", data="-", imitate_set=("obs=h",)))
    assert "obs" not in panda and block["obs"] == "h+proprio" and "obs" not in paper
    same = ("reward", "advance", "off_gate", "seed", "rep_steps")  # the rest (the PPO budget is per env)
    assert {k: block[k] for k in same} == {k: panda[k] for k in same}
    assert obs_of(None) == obs_of("h") == {} and obs_of("h+proprio") == {"obs": "h+proprio"}
