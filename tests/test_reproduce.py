from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tpil.errors import TpilError
from tpil.reproduce.command import ReproduceConfig
from tpil.reproduce.markdown import format_markdown
from tpil.reproduce.representation import reproduce
from tpil.reproduce.rows import PAPER_TABLE1

TINY = ("k=4", "xi=2", "groups=2", "h_groups=2", "h_views=2", "width=4")  # --set, for every representation


def test_table1_runs_every_row_with_the_same_budget(tiny_dataset: Path, tmp_path: Path) -> None:
    cfg = ReproduceConfig(
        table="1", data=str(tiny_dataset), out=str(tmp_path), steps=2, seeds=(0,), jobs=1, set=TINY
    )
    summary = reproduce(cfg)
    rows = {r["row"]: r for r in summary["rows"]}
    assert set(rows) == set(PAPER_TABLE1)
    assert rows["ours 8-d v"]["paper"] == 0.1550 and rows["multi-view TCN"]["paper"] == 0.2861
    for r in rows.values():
        assert len(r["per_seed"]) == 1 and r["alignment_error_mean"] == r["per_seed"][0]
    run_summary = json.loads((tmp_path / "table1" / "ours_8d_v-s0" / "train_summary.json").read_text())
    assert rows["ours 8-d v"]["per_seed"] == [run_summary["alignment_error"]]  # the table reads its runs
    saved = json.loads((tmp_path / "table1.json").read_text())
    assert saved["steps"] == 2 and len(saved["rows"]) == 5
    md = format_markdown(summary)
    assert md.count("\n") == 6 and "0.1550" in md
    for slug in ("multiview_TCN-s0", "ours_8d_v-s0"):
        assert (tmp_path / "table1" / slug / "config.json").exists()


def test_bad_table(tiny_dataset: Path, tmp_path: Path) -> None:
    with pytest.raises(TpilError, match="--table"):
        reproduce(ReproduceConfig(table="9", data=str(tiny_dataset), out=str(tmp_path)))
    with pytest.raises(TpilError, match="--table must be 1 or 2"):  # not a representation table
        reproduce(ReproduceConfig(table="3", data=str(tiny_dataset), out=str(tmp_path)))
    with pytest.raises(TpilError, match="--data"):
        reproduce(ReproduceConfig(table="1", data=str(tmp_path / "none.h5"), out=str(tmp_path)))


def test_table3_prints_the_paper_column_of_its_env() -> None:
    from tpil.reproduce.markdown import format_imitation_table
    from tpil.reproduce.rows import PAPER_TABLE3

    row = {"row": "random policy", "success_mean": 0.0, "success_std": 0.0, "success_per_seed": [0.0, 0.0],
           "continuous_reward_mean": 9.0, "continuous_reward_std": 1.0}  # fmt: skip
    for column, paper in (("Minecraft", "0.00 / 10.3 +- 9.47"), ("Panda", "0.00 / 48.4 +- 11.00")):
        col = 0 if column == "Minecraft" else 1
        r = {**row, "paper": list(PAPER_TABLE3["random policy"][col])}
        text = format_imitation_table({"table": "3", "seeds": [0, 1], "paper_column": column, "rows": [r]})
        assert f"paper ({column})" in text and paper in text and "0.00, 0.00" in text
        assert "run the paper's settings (`tpil imitate --preset paper`" in text  # each table says so
    assert PAPER_TABLE3["ours (third-person)"][0] == (0.52, 21.9, 10.5)


def test_ppo_episodes_last_the_env_episode_or_the_demo() -> None:
    from tpil.envs import default_max_steps
    from tpil.rl.envs import episode_length

    assert default_max_steps("tpil/PandaPick-v0") == 40
    assert default_max_steps("tpil/BlockWorldReach-v0") == 100
    assert episode_length("tpil/BlockWorldReach-v0") == 100  # the env's, whatever the demo's length
    assert episode_length("tpil/PandaPick-v0", 20) == 20
    with pytest.raises(TpilError, match="--episode-length"):
        episode_length("tpil/PandaPick-v0", 0)


def test_imitation_tables_resume_row_by_row(tiny_dataset: Path, tmp_path: Path) -> None:
    from tpil.reproduce.imitation import reproduce_imitation
    from tpil.reproduce.markdown import format_imitation_table

    cfg = ReproduceConfig(
        table="3", data=str(tiny_dataset), out=str(tmp_path), imitation_steps=1, ppo_steps=64, seeds=(0, 1),
        rows=("random", "ours-tpv"), n_envs=2, vec="dummy", eval_every=64, eval_episodes=2, final_episodes=4,
        check_episodes=2, set=TINY,
    )  # fmt: skip
    summary = reproduce_imitation(cfg)
    rows = {r["slug"]: r for r in summary["rows"]}
    assert list(rows) == ["random", "ours-tpv"] and rows["ours-tpv"]["seeds"] == [0, 1]
    assert rows["ours-tpv"]["paper"] == [0.44, 71.2, 7.01]  # Table III, Panda column
    result = tmp_path / "table3" / "ours-tpv-s1" / "imitate.json"
    first = result.stat().st_mtime_ns
    assert (
        json.loads((tmp_path / "table3.json").read_text())["rows"][1]["success_per_seed"]
        == (rows["ours-tpv"]["success_per_seed"])
    )
    again = reproduce_imitation(cfg)  # every result exists: nothing reruns, the same table
    assert result.stat().st_mtime_ns == first and again["rows"] == summary["rows"]
    from dataclasses import replace

    reproduce_imitation(replace(cfg, rows=("ours-tpv",), seeds=(1,), force=True))
    assert result.stat().st_mtime_ns != first
    assert "| ours (third-person) |" in format_imitation_table(summary)
    with pytest.raises(TpilError, match="--rows"):
        reproduce_imitation(replace(cfg, rows=("bogus",)))


def test_imitation_table_keeps_seeds_whose_run_folders_are_gone(tiny_dataset: Path, tmp_path: Path) -> None:
    """A table carried to a machine without its run folders: seed 1 runs there, seed 0 stays the JSON's
    record (not rerun), and a row of an older table without per-seed records is carried over as it was."""
    import shutil
    from dataclasses import replace

    from tpil.reproduce.imitation import reproduce_imitation

    cfg = ReproduceConfig(
        table="3", data=str(tiny_dataset), out=str(tmp_path), imitation_steps=1, ppo_steps=64, seeds=(0,),
        rows=("random", "ours-tpv"), n_envs=2, vec="dummy", eval_every=64, eval_episodes=2, final_episodes=4,
        check_episodes=2, set=TINY,
    )  # fmt: skip
    first = {r["slug"]: r for r in reproduce_imitation(cfg)["rows"]}
    seed0 = first["ours-tpv"]["seed_results"]["0"]
    assert seed0["success_rate"] == first["ours-tpv"]["success_per_seed"][0]
    assert list(seed0["curve"]) == ["64"]  # one evaluation at 64 steps; the final entry is not a point
    table = tmp_path / "table3.json"
    old = json.loads(table.read_text())
    legacy = next(r for r in old["rows"] if r["slug"] == "random")
    del legacy["seed_results"]  # as a table written before per-seed records existed
    table.write_text(json.dumps(old))
    shutil.rmtree(tmp_path / "table3")  # the run folders and the ledger stay behind: only the JSON travels
    shutil.rmtree(tmp_path / "ledger")
    both = {r["slug"]: r for r in reproduce_imitation(replace(cfg, rows=("ours-tpv",), seeds=(0, 1)))["rows"]}
    assert not (tmp_path / "table3" / "ours-tpv-s0").exists()  # seed 0 was not rerun
    assert (tmp_path / "table3" / "ours-tpv-s1" / "imitate.json").exists()
    ours = both["ours-tpv"]
    assert ours["seeds"] == [0, 1] and ours["seed_results"]["0"] == seed0
    s1 = json.loads((tmp_path / "table3" / "ours-tpv-s1" / "imitate.json").read_text())
    assert ours["success_per_seed"] == [seed0["success_rate"], s1["success_rate"]]
    want = (seed0["continuous_reward_mean"] + s1["continuous_reward_mean"]) / 2
    assert ours["continuous_reward_mean"] == pytest.approx(want)
    assert both["random"] == legacy  # not run by this call, no folder: the older row as it was


def test_ceiling_row_reads_the_ladders_record_when_its_runs_are_gone(
    tiny_dataset: Path, tmp_path: Path
) -> None:
    """Table III's ceiling is the ladder's (b) row: with the ladder's run folders deleted, its per-seed
    record in tableladder.json is the ceiling's result; nothing is trained for it."""
    import shutil
    from dataclasses import replace

    from tpil.reproduce.imitation import reproduce_imitation

    cfg = ReproduceConfig(
        table="ladder", data=str(tiny_dataset), out=str(tmp_path), imitation_steps=1, ppo_steps=64,
        seeds=(0,), rows=("b-ours-h-w64",), n_envs=2, vec="dummy", eval_every=64, eval_episodes=2,
        final_episodes=4, set=TINY,
    )  # fmt: skip
    ladder = reproduce_imitation(cfg)["rows"][0]
    shutil.rmtree(tmp_path / "tableladder")
    t3 = reproduce_imitation(replace(cfg, table="3", policy_width=64, rows=("ceiling-ours-w64",)))
    assert not (tmp_path / "tableladder").exists() and not (tmp_path / "table3").exists()  # nothing ran
    ceiling = next(r for r in t3["rows"] if r["slug"] == "ceiling-ours-w64")
    assert ceiling["seed_results"] == ladder["seed_results"]


def test_fig5_subsets_keep_the_test_split(tiny_dataset: Path, tmp_path: Path) -> None:
    from dataclasses import replace

    from tpil.data.dataset import open_dataset
    from tpil.reproduce.imitation import reproduce_imitation
    from tpil.reproduce.markdown import format_imitation_table
    from tpil.viz.reward import plot_fig5

    cfg = ReproduceConfig(
        table="fig5", data=str(tiny_dataset), out=str(tmp_path), imitation_steps=1, ppo_steps=32,
        seeds=(0,), fig5_trajectories=(2, 4), n_envs=2, vec="dummy", eval_every=32, eval_episodes=2,
        final_episodes=2, check_episodes=2, set=TINY,
    )  # fmt: skip
    first = reproduce_imitation(replace(cfg, fig5_trajectories=(4,)))
    assert [p["train_trajectories"] for p in first["points"]] == [4]
    summary = reproduce_imitation(cfg)  # 4 is read back, 2 is run: the file holds both, in order
    assert [p["train_trajectories"] for p in summary["points"]] == [2, 4]
    assert summary["points"][1] == first["points"][0]
    assert json.loads((tmp_path / "fig5.json").read_text())["points"] == summary["points"]
    lines = format_imitation_table(summary).splitlines()
    c = summary["points"][0]["continuous_reward_mean"]
    assert (
        lines[2]
        == f"| 2 | {summary['points'][0]['success_mean']:.2f} | "
        + f"{summary['points'][0]['success_per_run'][0]:.2f} | {c:.1f} |"
    )
    # one run a demonstration (the tiny set has one test trajectory), one PPO seed each, named for both
    assert summary["points"][0]["demos"] == ["traj_0002"] and summary["points"][0]["seeds"] == [0]
    assert (tmp_path / "fig5" / "ours-tpv-n2-ordered-traj_0002-s0" / "imitate.json").exists()
    with open_dataset(tiny_dataset) as full, open_dataset(tmp_path / "fig5" / "data" / "train2.h5") as sub:
        assert sub.split_names("train") == full.split_names("train")[:2]
        assert sub.split_names("test") == full.split_names("test")
    assert plot_fig5(summary, tmp_path / "fig5.png").stat().st_size > 5000
    with pytest.raises(TpilError, match="cannot take 9"):
        reproduce_imitation(replace(cfg, fig5_trajectories=(9,)))
    # each count's representation is kept with its fingerprint, which names how many trajectories it saw;
    # one kept under another count's name is refused, not imitated from
    reps = tmp_path / "fig5" / "reps"
    for n in (2, 4):
        fp = json.loads((reps / f"ours-n{n}-1" / "fingerprint.json").read_text())
        assert fp["data"]["train_trajectories"] == n and fp["train"]["steps"] == 1
    wrong = (reps / "ours-n4-1" / "fingerprint.json").read_bytes()
    (reps / "ours-n2-1" / "fingerprint.json").write_bytes(wrong)
    for f in (tmp_path / "fig5").glob("ours-tpv-n2-*/imitate.json"):
        f.unlink()  # the count's run must be made again, from the (now wrong) kept representation
    with pytest.raises(TpilError, match="train_trajectories: 4 there, 2 here"):
        reproduce_imitation(replace(cfg, fig5_trajectories=(2,)))


def test_progress_line_counts_only_the_rows_this_call_ran(capsys: pytest.CaptureFixture[str]) -> None:
    from tpil.reproduce.plan import Progress

    p = Progress(total=4, t0=0.0)
    import tpil.reproduce.plan as ra

    clock = iter([60.0, 120.0, 240.0])
    orig = ra.time.perf_counter
    ra.time.perf_counter = lambda: next(clock)  # type: ignore[assignment]
    try:
        p(True)  # read from disk at 1 min
        p(False)  # ran: 2 min for the one row that ran
        p(False)
    finally:
        ra.time.perf_counter = orig  # type: ignore[assignment]
    out = capsys.readouterr().out.splitlines()
    assert out[0].endswith("row 1 of 4, elapsed 1.0 min, estimated remaining unknown")
    assert out[1].endswith("row 2 of 4, elapsed 2.0 min, estimated remaining 4 min")  # 2 min/row x 2 left
    assert out[2].endswith("row 3 of 4, elapsed 4.0 min, estimated remaining 2 min")  # 4 min / 2 ran x 1 left
    known = Progress(total=10, to_run=2, t0=0.0)  # 8 of the 10 rows are recorded: only 1 more will run
    ra.time.perf_counter = lambda: 180.0  # type: ignore[assignment]
    try:
        known(False)
    finally:
        ra.time.perf_counter = orig  # type: ignore[assignment]
    assert capsys.readouterr().out.strip().endswith("row 1 of 10, elapsed 3.0 min, estimated remaining 3 min")


def test_table1_resumes_row_by_row(
    tiny_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = ReproduceConfig(
        table="1", data=str(tiny_dataset), out=str(tmp_path), steps=2, seeds=(0,), jobs=1, set=TINY
    )
    first = reproduce(cfg)
    marker = tmp_path / "table1" / "ours_8d_v-s0" / "model.safetensors"
    stamp = marker.stat().st_mtime_ns
    capsys.readouterr()
    again = reproduce(cfg)
    assert capsys.readouterr().out.count("(finished before)") == 5  # every row read back, none retrained
    assert marker.stat().st_mtime_ns == stamp
    assert [r["per_seed"] for r in again["rows"]] == [r["per_seed"] for r in first["rows"]]
    import dataclasses

    forced = reproduce(dataclasses.replace(cfg, force=True, seeds=(0,)))
    assert marker.stat().st_mtime_ns != stamp and len(forced["rows"]) == 5


def test_table1_keeps_each_seed_so_deleted_runs_are_not_retrained(
    tiny_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import dataclasses
    import shutil

    cfg = ReproduceConfig(
        table="1", data=str(tiny_dataset), out=str(tmp_path), steps=2, seeds=(0, 1), jobs=1, set=TINY
    )
    seen = []  # the table on disk after each (row, seed): written as it goes
    first = reproduce(
        cfg, on_row=lambda skipped: seen.append(json.loads((tmp_path / "table1.json").read_text()))
    )
    assert [len(t["rows"]) for t in seen[:3]] == [1, 1, 2] and seen[0]["rows"][0]["seeds"] == [0]
    assert not seen[0]["complete"] and first["complete"]
    shutil.rmtree(tmp_path / "table1")  # another machine, or the run folders deleted
    capsys.readouterr()
    again = reproduce(cfg)
    assert capsys.readouterr().out.count("(recorded in the table)") == 10
    assert not (tmp_path / "table1").exists()  # nothing retrained
    assert json.dumps(again["rows"]) == json.dumps(first["rows"])
    more = reproduce(dataclasses.replace(cfg, steps=3, seeds=(0,)))  # another budget: records do not fit
    assert (tmp_path / "table1" / "ours_8d_v-s0" / "model.safetensors").exists() and more["steps"] == 3


def test_table2_full_loss_is_read_from_table1s_record_of_the_same_run(
    tiny_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import shutil

    one = ReproduceConfig(
        table="1", data=str(tiny_dataset), out=str(tmp_path), steps=2, seeds=(0,), jobs=1, set=TINY
    )
    t1 = reproduce(one)
    shutil.rmtree(tmp_path / "table1")  # only the JSON records are left
    capsys.readouterr()
    t2 = reproduce(ReproduceConfig(
        table="2", data=str(tiny_dataset), out=str(tmp_path), steps=2, seeds=(0,), jobs=1, set=TINY
    ))  # fmt: skip
    out = capsys.readouterr().out
    assert out.count("(recorded by another table)") == 1  # the full loss is Table I's ours 8-d v
    assert not (tmp_path / "table2" / "L_tc_p_L_permute_p_L_recon-s0").exists()
    assert (tmp_path / "table2" / "L_tc_p_L_recon-s0" / "model.safetensors").exists()  # the others train
    full = next(r for r in t2["rows"] if r["row"] == "L_tc + L_permute + L_recon")
    ours8 = next(r for r in t1["rows"] if r["row"] == "ours 8-d v")
    assert full["per_seed"] == ours8["per_seed"]
    assert "unseen_alignment_error" not in full["seed_results"]["0"]


@pytest.mark.slow
def test_reproduce_all_end_to_end_on_a_tiny_set(tiny_dataset: Path, tmp_path: Path) -> None:
    """Every stage of --all at toy budgets, then again: the second call runs no row."""
    import subprocess
    import sys

    args = ["reproduce", "--all", "--data", str(tiny_dataset), "--out", str(tmp_path / "res"), "--steps", "2",
            "--imitation-steps", "3", "--ppo-steps", "16", "--seeds", "0", "--n-envs", "2",
            "--eval-episodes", "1", "--final-episodes", "2",
            "--fig5-data", str(tiny_dataset), "--fig5-trajectories", "2", "--set", "k=4", "--set", "xi=2",
            "--set", "groups=2", "--set", "h_groups=2", "--set", "h_views=2", "--set", "width=4"]  # fmt: skip
    r = subprocess.run(
        [sys.executable, "-m", "tpil.cli", *args], capture_output=True, text=True, timeout=3000
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert "row 1 of" in r.stdout and (tmp_path / "res" / "report.html").exists()
    for f in ("table1.json", "table2.json", "table3.json", "tableladder.json", "fig5.json", "fig5.png"):
        assert (tmp_path / "res" / f).exists(), f
    assert list((tmp_path / "res" / "figures" / "representation").glob("*.png"))
    reps = sorted(p.name for p in (tmp_path / "res" / "reps").iterdir())  # imitation's own budget
    assert reps == ["ours-3", "tcn-multi-3", "tcn-single-3"], reps
    assert json.loads((tmp_path / "res" / "table3.json").read_text())["rep_steps"] == 3
    assert json.loads((tmp_path / "res" / "table1.json").read_text())["steps"] == 2
    again = subprocess.run(
        [sys.executable, "-m", "tpil.cli", *args], capture_output=True, text=True, timeout=3000
    )
    assert again.returncode == 0 and "(0 run now)" in again.stdout, again.stdout[-2000:]


def test_ladder_table_reads_its_curve_at_fifths_of_the_budget() -> None:
    from tpil.reproduce.markdown import format_imitation_table

    row = {"row": "(a) privileged state", "success_mean": 0.89, "success_std": 0.01,
           "success_per_seed": [0.89, 0.9, 0.88], "curve": {"10000": 0.11, "20000": 0.74, "30000": 0.875,
           "40000": 0.88, "50000": 0.87, "60000": 0.5}}  # fmt: skip
    bw = format_imitation_table({"table": "ladder", "ppo_steps": 50_000, "rows": [row]}).splitlines()
    assert "at 10k / 20k / 30k / 40k / 50k steps" in bw[0]
    assert bw[2].endswith("| 0.11 / 0.74 / 0.88 / 0.88 / 0.87 |")  # 60k lies past the budget: not shown
    panda = format_imitation_table({"table": "ladder", "ppo_steps": 100_000, "rows": [row]}).splitlines()
    assert "at 20k / 40k / 60k / 80k / 100k steps" in panda[0]
    assert panda[2].endswith("| 0.74 / 0.88 / 0.50 / - / - |")


def test_wider_policy_rows_sit_beside_the_papers_row_of_the_same_name() -> None:
    from tpil.reproduce.imitation import _summary, seed_record
    from tpil.reproduce.rows import table3_rows

    rows = table3_rows("progress", 64)
    one = seed_record({"success_rate": 0.4, "continuous_reward_mean": 50.0})
    results = {r.slug: {0: one} for r in rows}
    cfg = ReproduceConfig(table="3", data="-")
    by_slug = {r["slug"]: r["paper"] for r in _summary(cfg, "blockworld", rows, results, 0.0)["rows"]}
    assert by_slug["ours-tpv-w64"] == [0.52, 21.9, 10.5]  # the Minecraft column
    assert by_slug["tcn-single-fpv-w64"] == [0.12, 12.6, 8.33]
    assert by_slug["random"] == [0.0, 10.3, 9.47]
    assert by_slug["ours-tpv-progress-w64"] is None  # not a row of the paper
    panda = {r["slug"]: r["paper"] for r in _summary(cfg, "panda", rows, results, 0.0)["rows"]}
    assert panda["ours-tpv-w64"] == [0.44, 71.2, 7.01]


def test_block_world_best_reward_rows_see_its_default_observation_and_keep_the_h_rows() -> None:
    from tpil.reproduce.imitation import selected_rows

    rows, shown = selected_rows(ReproduceConfig(table="3", env="blockworld", data="-", policy_width=64))
    by_slug = {r.slug: r for r in rows}
    ours = by_slug["ours-tpv-ordered-hp-w64"]  # the default reward's row sees h+proprio, and says so
    assert (
        ours.obs == "h+proprio"
        and ours.name == "ours (third-person), ordered reward, h+proprio, 64-64 policy"
    )
    assert by_slug["ours-tpv-w64"].obs == "h" and by_slug["tcn-single-fpv-w64"].obs == "h"  # the paper's rows
    assert "ours-tpv-ordered-w64" not in by_slug  # h with the default reward is not run again there ...
    assert {"ours-tpv-progress-w64", "ours-tpv-ordered-w64"} <= {r.slug for r in shown}  # ... but still shown
    panda, _ = selected_rows(ReproduceConfig(table="3", env="panda", data="-", policy_width=64))
    assert {r.obs for r in panda if r.reward == "ordered"} == {"h"} and "ours-tpv-ordered-w64" in {
        r.slug for r in panda
    }


def test_a_table_run_with_another_best_reward_still_shows_the_default_rewards_rows() -> None:
    """A call with --best-reward progress rewrites the table JSON from its shown rows: the default reward's
    rows measured in the same folder must stay in it (they were dropped once)."""
    from tpil.reproduce.imitation import selected_rows

    cfg = ReproduceConfig(table="3", env="blockworld", data="-", policy_width=64, best_reward="progress")
    rows, shown = selected_rows(cfg)
    assert "ours-tpv-progress-hp-w64" in {r.slug for r in rows} and "ours-tpv-ordered-hp-w64" not in {
        r.slug for r in rows
    }
    assert {"ours-tpv-ordered-hp-w64", "ours-tpv-progress-hp-w64"} <= {r.slug for r in shown}


def test_table1_adds_the_unseen_cameras_and_the_probes(
    tiny_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tpil.data.collect import CollectConfig, collect
    from tpil.data.dataset import open_dataset
    from tpil.data.samplers import FrameStore
    from tpil.evaluate import evaluate_model
    from tpil.models import load

    unseen = tmp_path / "panda-unseen.h5"
    collect(CollectConfig(trajectories=2, views=3, size=32, out=str(unseen), workers=1, rig="unseen",
                          test_fraction=0.0, seed=50, env_kwargs={"max_steps": 12}),
            progress=False)  # fmt: skip
    cfg = ReproduceConfig(table="1", data=str(tiny_dataset), out=str(tmp_path / "res"), steps=2, seeds=(0,),
                          jobs=1, set=TINY, unseen_data=str(unseen))  # fmt: skip
    summary = reproduce(cfg)
    rows = {r["row"]: r for r in summary["rows"]}
    with open_dataset(unseen) as ds:
        store = FrameStore.load(ds, "all")
    for row, slug in (("ours 8-d v", "ours_8d_v"), ("multi-view TCN", "multiview_TCN")):
        model, _ = load(tmp_path / "res" / "table1" / f"{slug}-s0")
        want = evaluate_model(model, store)["alignment_error"]  # the run's model on every unseen trajectory
        assert rows[row]["unseen_per_seed"] == [pytest.approx(want, abs=1e-9)]
        assert rows[row]["unseen_over_rig"] == pytest.approx(want / rows[row]["alignment_error_mean"])
    assert np.isfinite(rows["ours 8-d v"]["probes"]["view_swap_mse"]["mean"])
    for no_v in ("multi-view TCN", "ours 0-d v"):  # nothing to probe or swap: no v
        assert np.isnan(rows[no_v]["probes"]["v_to_camera_accuracy"]["mean"])
    table = format_markdown(summary).splitlines()
    assert "unseen cameras" in table[0] and len(table[2].split("|")) == len(table[0].split("|"))
    on_disk = json.loads((tmp_path / "res" / "table1.json").read_text())  # NaN written as null
    assert format_markdown(on_disk).splitlines() == table
    tcn_line = next(line for line in table if line.startswith("| multi-view TCN"))
    assert tcn_line.split("|")[7].strip() == "-"  # v -> camera
    stamp = (tmp_path / "res" / "table1" / "ours_8d_v-s0" / "eval-all-panda-unseen.json").stat().st_mtime_ns
    capsys.readouterr()
    again = reproduce(cfg)
    assert (
        tmp_path / "res" / "table1" / "ours_8d_v-s0" / "eval-all-panda-unseen.json"
    ).stat().st_mtime_ns == stamp
    assert json.dumps(again["rows"]) == json.dumps(summary["rows"])  # read back (NaN != NaN in ==)
    with pytest.raises(TpilError, match="--unseen-data"):
        _ = ReproduceConfig(table="1", unseen_data=str(tmp_path / "nope.h5")).unseen_path


def test_reproduce_all_plans_table3_as_benchmarks_gives_it() -> None:
    from tpil.reproduce.plan import plan, table3_plan

    cmd = ReproduceConfig(all=True)
    assert table3_plan(cmd) == [
        (0, ("random", "tcn-single-fpv", "ours-fpv", "tcn-multi-tpv", "ours-tpv")),
        (
            64,
            (
                "ceiling-ours-w64",
                "tcn-single-fpv-ordered-w64",
                "ours-fpv-ordered-w64",
                "tcn-multi-tpv-ordered-w64",
                "ours-tpv-ordered-w64",
            ),
        ),
    ]  # fmt: skip  (the extra rows take tpil imitate's default reward)
    stages = plan(cmd, "panda")  # the progress line counts those rows, 3 seeds each
    assert stages["table 3, paper policy"] + stages["table 3, 64-64 policy"] == 10 * 3
    assert stages["table 1"] == 15 and stages["table 2"] == 21 and stages["ladder"] == 15
    assert stages["fig5"] == 4 and "fig5" not in plan(cmd, "blockworld")  # one seed per count
    both = ReproduceConfig(all=True, steps=3000, imitation_steps=1500)
    assert (both.rep_steps, both.imitation_rep_steps) == (3000, 1500)
    assert ReproduceConfig(all=True, steps=3000).imitation_rep_steps == 3000  # one budget unless told
    with pytest.raises(TpilError, match="--imitation-steps"):
        ReproduceConfig(all=True, imitation_steps=0)
    cosine = table3_plan(ReproduceConfig(all=True, best_reward="cosine"))[1][1]
    assert "ours-tpv-cosine-w64" in cosine and not any("progress" in s for s in cosine)


def test_plan_says_what_is_recorded_and_runs_nothing(
    tiny_dataset: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tpil.reproduce.plan import show_plan

    out = tmp_path / "res"
    cmd = ReproduceConfig(all=True, data=str(tiny_dataset), out=str(out), steps=2, seeds=(0,),
                          fig5_data=str(tiny_dataset), fig5_trajectories=(2,), set=TINY)  # fmt: skip
    before = show_plan(cmd)
    assert not out.exists()  # nothing trained, nothing written
    assert before["panda, table 1"] == {"rows": 5, "to_run": 5}
    assert before["panda, ladder"] == {"rows": 5, "to_run": 5}
    printed = capsys.readouterr().out
    assert "panda, table 1: 0 of 5 recorded; to run: multi-view TCN (1 seed), ours 0-d v (1 seed)" in printed
    reproduce(ReproduceConfig(table="1", data=str(tiny_dataset), out=str(out), steps=2, seeds=(0,), jobs=1,
                              set=TINY))  # fmt: skip
    after = show_plan(cmd)
    assert after["panda, table 1"]["to_run"] == 0
    assert after["panda, table 2"] == {"rows": 7, "to_run": 6}  # the full loss is Table I's ours 8-d v


def test_imitation_representations_train_in_fp32_even_where_bf16_is_the_default(
    tiny_dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Table III's representations are fp32 NCHW on any CPU (imitation from bf16 ones failed once)."""
    from tpil.reproduce.imitation import representation
    from tpil.train import config as config_mod

    monkeypatch.setattr(config_mod, "native_bf16", lambda device: True)
    monkeypatch.setattr(config_mod, "fast_channels_last", lambda device: True)
    cfg = ReproduceConfig(table="3", data=str(tiny_dataset), out=str(tmp_path), imitation_steps=1, set=TINY)
    saved = json.loads((Path(representation(cfg, "ours")) / "config.json").read_text())["train"]
    assert (saved["precision"], saved["channels_last"]) == ("fp32", "off")
    wide = ReproduceConfig(table="3", data=str(tiny_dataset), out=str(tmp_path / "b"), imitation_steps=1,
                           set=(*TINY, "precision=bf16"))  # fmt: skip
    saved = json.loads((Path(representation(wide, "ours")) / "config.json").read_text())["train"]
    assert saved["precision"] == "bf16"  # an explicit --set still wins


def test_table1_adds_the_off_path_probe(tmp_path: Path) -> None:
    """Each seed's record holds the off-path probe of its run (Panda), the row its mean, the markdown both."""
    from tpil.data.collect import CollectConfig, collect
    from tpil.evaluate import embed_frames
    from tpil.models import load
    from tpil.offpath import off_path_probe

    data = tmp_path / "d.h5"
    collect(CollectConfig(trajectories=5, views=2, size=16, out=str(data), workers=1, test_fraction=0.4,
                          env_kwargs={"max_steps": 10}), progress=False)  # fmt: skip
    cfg = ReproduceConfig(table="1", data=str(data), out=str(tmp_path / "res"), steps=2, seeds=(0,), jobs=1,
                          set=TINY, rows=("ours_8d_v",))  # fmt: skip
    (row,) = reproduce(cfg)["rows"]
    model, _ = load(tmp_path / "res" / "table1" / "ours_8d_v-s0")
    want = off_path_probe(model, str(data), embed_frames)
    assert want is not None
    for key in ("decay_spearman", "decay_ceiling", "false_match_rate"):
        assert row["off_path"][key]["mean"] == pytest.approx(want[key], abs=1e-9)
        assert row["seed_results"]["0"]["off_path"][key] == pytest.approx(want[key], abs=1e-9)
    head, _, line = format_markdown(reproduce(cfg)).splitlines()  # read back, not measured again
    assert "false matches" in head and f"{want['false_match_rate']:.3f}" in line
    assert f"{want['decay_spearman']:.3f} ({want['decay_ceiling']:.2f})" in line
