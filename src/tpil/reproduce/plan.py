"""``tpil reproduce --all``: the whole paper in one resumable command, for one env or both.

Per env: collect the datasets that are missing (Panda: also 10 trajectories of the unseen camera rig for
Table I's generalisation column), Tables I and II, the learnability ladder, Table III (the paper's rows
with the paper's policy; the env-reward ceiling and the best reward of every representation with the
64-64 policy that the ladder showed PPO needs), Fig. 5
(Panda), the figures of the representations and of one imitation run, then one HTML report. Every row
writes its result as it finishes and is read back, not rerun, on the next call (``--force`` reruns).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from tpil.data.collect import CollectConfig, collect
from tpil.errors import TpilError
from tpil.report import ReportConfig, build_report
from tpil.reproduce.command import ReproduceConfig
from tpil.reproduce.imitation import (
    pending_rows,
    reproduce_imitation,
    selected_rows,
    table3_rows,
)
from tpil.reproduce.representation import pending, reproduce, table_rows
from tpil.reproduce.rows import (
    PAPER_ROWS,
    default_obs,
)
from tpil.viz.figures import FiguresConfig, make_figures
from tpil.viz.reward import plot_fig5


@dataclass
class Progress:
    """``row k of n, elapsed, estimated remaining``: the estimate is the mean time of the rows this call
    actually ran (rows read back from disk take none) times the rows still to run (``to_run``: the rows
    :func:`pending` found, all rows when not given)."""

    total: int
    to_run: int | None = None
    done: int = 0
    ran: int = 0
    t0: float = field(default_factory=time.perf_counter)

    def __call__(self, skipped: bool) -> None:
        self.done += 1
        self.ran += not skipped
        elapsed = time.perf_counter() - self.t0
        left = self.total - self.done if self.to_run is None else max(self.to_run - self.ran, 0)
        eta = f"{elapsed / self.ran * left / 60:.0f} min" if self.ran else "unknown"
        print(f"[reproduce --all] row {self.done} of {self.total}, elapsed {elapsed / 60:.1f} min, "
              f"estimated remaining {eta}", flush=True)  # fmt: skip


def _collect_missing(env: str, data: str, fig5: str | None, unseen: bool) -> None:
    wanted = [(data, CollectConfig(env=env, trajectories=30 if env == "panda" else 8,
                                   views=9 if env == "panda" else 8, out=data))]  # fmt: skip
    if fig5:
        wanted.append((fig5, CollectConfig(env="panda", trajectories=50, out=fig5, seed=100)))
    if unseen:  # Table I's unseen-camera column: 10 new trajectories seen by the unseen rig
        path = str(Path(data).parent / f"{env}-unseen.h5")
        wanted.append((path, CollectConfig(env=env, trajectories=10, views=9, out=path, seed=5000,
                                           test_fraction=0.0, rig="unseen")))  # fmt: skip
    for path, cfg in wanted:
        if not Path(path).exists():
            print(f"[reproduce --all] collecting {path}", flush=True)
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            collect(cfg)


def table3_plan(cmd: ReproduceConfig) -> list[tuple[int, tuple[str, ...]]]:
    """Table III as BENCHMARKS.md gives it: the paper's rows with the paper's policy (or ``--policy-width``),
    and the rows beyond the paper (the env-reward ceiling, the best reward for every representation) with
    the 64-64 policy the learnability ladder showed PPO needs."""
    wide = [r.slug for r in table3_rows(cmd.best_reward, 64, default_obs(cmd.env)) if r.rep is not None and
            (r.reward == "env" or r.reward == cmd.best_reward)]  # fmt: skip
    return [(cmd.policy_width, PAPER_ROWS), (64, tuple(wide))]


Stage = tuple[str, ReproduceConfig]  # (name, the config of the one table it runs)


def stages(cmd: ReproduceConfig, env: str) -> list[Stage]:
    """The stages of one env in the order they run, each with the config of its table (the command's, with
    ``all`` off and the table and what differs per stage replaced)."""
    one = replace(cmd, env=env, all=False, table="1")
    _ = one.unseen  # a missing --unseen-data is refused before any work
    out: list[Stage] = [(f"table {t}", replace(one, table=t)) for t in "12"]
    base = replace(one, table="ladder", rows=())
    out.append(("ladder", base))
    for width, rows in table3_plan(one):
        policy = f"{width}-{width}" if width else "paper"
        out.append((f"table 3, {policy} policy", replace(base, table="3", policy_width=width, rows=rows)))
    if env == "panda":
        out.append(("fig5", replace(base, table="fig5", data=cmd.fig5_data, seeds=(0,), rows=(),
                                    fig5_reward=cmd.best_reward, policy_width=64)))  # fmt: skip
    return out


def _representation(cfg: ReproduceConfig) -> bool:
    """Whether the stage is Table I or II (:mod:`~tpil.reproduce.representation`), not an imitation one."""
    return cfg.table in ("1", "2")


def stage_rows(cfg: ReproduceConfig) -> int:
    """(row, seed)s of one stage (for the progress line)."""
    if _representation(cfg):
        return len(table_rows(cfg.table, cfg.rows)) * len(cfg.seeds)
    if cfg.table == "fig5":
        return len(cfg.fig5_trajectories) * len(cfg.seeds)
    return len(selected_rows(cfg)[0]) * len(cfg.seeds)


def plan(cmd: ReproduceConfig, env: str) -> dict[str, int]:
    """(row, seed)s per stage of one env."""
    return {name: stage_rows(cfg) for name, cfg in stages(cmd, env)}


def stage_pending(cfg: ReproduceConfig) -> list[tuple[str, int]]:
    """The (row, seed)s of a stage that would run now; a stage whose dataset is missing runs whole."""
    if not Path(cfg.data_path).exists():
        return [("(dataset not collected yet)", -1)] * stage_rows(cfg)
    return pending(cfg) if _representation(cfg) else pending_rows(cfg)


def show_plan(cmd: ReproduceConfig) -> dict[str, Any]:
    """``--plan``: per env and stage, how many (row, seed)s are recorded and which would run; runs
    nothing."""
    envs = ["panda", "blockworld"] if cmd.env == "both" else [cmd.env]
    return {f"{env}, {name}": show_stage(f"{env}, {name}", cfg) for env in envs
            for name, cfg in stages(cmd, env)}  # fmt: skip


def show_stage(name: str, cfg: ReproduceConfig) -> dict[str, int]:
    """Print one stage's line of ``--plan``: its (row, seed)s recorded, and those that would run."""
    todo = stage_pending(cfg)
    n = stage_rows(cfg)
    counts = {r: sum(x == r for x, _ in todo) for r in dict.fromkeys(r for r, _ in todo)}
    what = "; to run: " if counts else ""
    what += ", ".join(f"{r} ({k} seed{'s' * (k > 1)})" for r, k in counts.items())
    print(f"{name}: {n - len(todo)} of {n} recorded{what}", flush=True)
    return {"rows": n, "to_run": len(todo)}


def reproduce_all(cmd: ReproduceConfig) -> dict[str, Any]:
    envs = ["panda", "blockworld"] if cmd.env == "both" else [cmd.env]
    if cmd.data and len(envs) > 1:
        raise TpilError("--data names one dataset; with --env both each env uses data/ENV.h5")
    if cmd.plan:
        return {"plan": show_plan(cmd)}
    per_env = {env: stages(cmd, env) for env in envs}
    todo = sum(len(stage_pending(c)) for st in per_env.values() for _, c in st)
    progress = Progress(sum(stage_rows(c) for st in per_env.values() for _, c in st), to_run=todo)
    reports = {}
    for env in envs:
        one = replace(cmd, env=env, all=False, table="1")
        unseen = env == "panda" and cmd.data is None  # beside the dataset --all collects, not the user's
        has_fig5 = any(name == "fig5" for name, _ in per_env[env])
        _collect_missing(env, one.data_path, cmd.fig5_data if has_fig5 else None, unseen)
        for name, cfg in per_env[env]:  # Table I looks for its unseen dataset as it runs: collected just now
            if _representation(cfg):
                reproduce(cfg, progress)
                continue
            summary = reproduce_imitation(cfg, progress)
            if name == "fig5":
                plot_fig5(summary, Path(one.out_dir) / "fig5.png")
        _figures(one, cmd.best_reward)
        reports[env] = build_report(ReportConfig(one.out_dir, data=one.data_path))["path"]
        print(f"[reproduce --all] {env}: report {reports[env]}", flush=True)
    return {"reports": reports, "rows": progress.total, "ran": progress.ran,
            "wall_seconds": time.perf_counter() - progress.t0}  # fmt: skip


def _figures(cmd: ReproduceConfig, best_reward: str) -> None:
    """The representation figures (ours beside multi-view TCN) and one imitation run's, under out/figures."""
    out = Path(cmd.out_dir)
    steps = cmd.imitation_rep_steps  # the representations the imitation tables trained
    ours, tcn = out / "reps" / f"ours-{steps}", out / "reps" / f"tcn-multi-{steps}"
    if ours.exists():
        make_figures(FiguresConfig(str(ours), str(out / "figures" / "representation"),
                                   compare=str(tcn) if tcn.exists() else None))  # fmt: skip
    slug = f"ours-tpv-{best_reward}-w64"
    runs = [out / "table3" / f"{slug}-s{s}" for s in cmd.seeds]
    run = next((r for r in runs if (r / "imitate.json").exists()), None)
    if run is not None:
        make_figures(FiguresConfig(str(run), str(out / "figures" / "imitation")))
    else:  # its seeds are recorded in table3.json, but their folders (policy, logs) are not here
        print(f"[reproduce --all] no imitation figures: no run folder of {slug} in {out / 'table3'}; "
              f"`tpil reproduce --table 3 --imitation-steps {steps} --policy-width 64 --rows {slug} "
              f"--seeds {cmd.seeds[0]} --force` "
              "makes one", flush=True)  # fmt: skip
