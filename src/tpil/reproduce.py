"""``tpil reproduce``: the paper's representation tables, every row trained and evaluated with the same
data, budget and seeds, ours next to the paper's numbers (Tables I and II, Panda column).
"""

from __future__ import annotations

import json
import multiprocessing
import os
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from tpil import checkpoint as ckpt
from tpil.errors import TpilError

PAPER_TABLE1 = {  # alignment error, (Minecraft, Panda)
    "multi-view TCN": (0.2725, 0.2861),
    "ours 0-d v": (0.2606, 0.2036),
    "ours 4-d v": (0.2398, 0.1892),
    "ours 8-d v": (0.2329, 0.1550),
    "ours 12-d v": (0.2571, 0.1999),
}
PAPER_TABLE2 = {  # Panda, 8-d v
    "L_tc + L_permute + L_recon": 0.1550,
    "L_tc + L_vmatch + L_recon": 0.2518,
    "L_tc + L_recon": 0.1922,
    "L_tc + L_permute": 0.1748,
    "L_tc": 0.1844,
    "5 L_tc + L_permute + L_recon": 0.1695,
    "L_tc + 5 L_permute + L_recon": 0.1616,
}

# row name -> (the run directory it makes under out/table<N>/, minus "-s<seed>"; its TrainConfig fields)
TABLE1_ROWS: dict[str, tuple[str, dict[str, Any]]] = {
    "multi-view TCN": ("multiview_TCN", {"model": "tcn-multi", "v_dim": 0}),
    "ours 0-d v": ("ours_0d_v", {"model": "dual-ae", "v_dim": 0}),
    "ours 4-d v": ("ours_4d_v", {"model": "dual-ae", "v_dim": 4}),
    "ours 8-d v": ("ours_8d_v", {"model": "dual-ae", "v_dim": 8}),
    "ours 12-d v": ("ours_12d_v", {"model": "dual-ae", "v_dim": 12}),
}
TABLE2_ROWS: dict[str, tuple[str, dict[str, Any]]] = {
    "L_tc + L_permute + L_recon": ("L_tc_p_L_permute_p_L_recon", {}),
    "L_tc + L_vmatch + L_recon": ("L_tc_p_L_vmatch_p_L_recon", {"permute": "vmatch"}),
    "L_tc + L_recon": ("L_tc_p_L_recon", {"permute": "none"}),
    "L_tc + L_permute": ("L_tc_p_L_permute", {"recon": False}),
    "L_tc": ("L_tc", {"permute": "none", "recon": False}),
    "5 L_tc + L_permute + L_recon": ("5_L_tc_p_L_permute_p_L_recon", {"alpha": 5.0}),
    "L_tc + 5 L_permute + L_recon": ("L_tc_p_5_L_permute_p_L_recon", {"beta": 5.0}),
}
BUDGETS = {"quick": 300, "paper": 1500}
TABLES = ("1", "2", "3", "ladder", "fig5", "demos")
ENVS = ("panda", "blockworld")


@dataclass(frozen=True)
class ReproduceCommand:
    """``tpil reproduce``: one paper table, every row, its JSON and markdown.

    :param table: 1 (alignment vs v_dim and TCN), 2 (loss ablations), 3 (imitation), ladder (PPO on the
        env's true reward), fig5 (success vs training trajectories), demos (imitation from many
        demonstrations, one PPO seed each, the default recipe).
    :param env: panda or blockworld (the paper's Minecraft column).
    :param data: dataset (default data/ENV.h5).
    :param out: runs and JSON (default results/, results/blockworld/ for the block world).
    :param budget: quick (300 steps) or paper (1500 steps, the default) per representation.
    :param steps: representation training steps per row (overrides budget).
    :param imitation_steps: training steps of the representations the imitation tables use (Table 3,
        ladder, fig5; default: --steps or the budget's). With --all, Tables 1 and 2 and the imitation tables
        may want different budgets.
    :param seeds: seeds per row, comma-separated.
    :param jobs: Tables 1 and 2: rows trained at once.
    :param ppo_steps: Table 3, ladder, fig5: PPO steps (default: the paper's, 100000 on panda, 50000 on
        blockworld).
    :param best_reward: Table 3's non-paper reward rows.
    :param policy_width: Table 3, fig5: policy width (0: the paper's, two layers of the input's width).
    :param fig5_reward: fig5's reward (the paper's figure uses its own reward).
    :param rows: Table 3, ladder: only these row slugs, comma-separated (all when empty).
    :param unseen_data: Table 1: a dataset of cameras the training rig does not have (``tpil collect panda
        --rig unseen``); every row is also evaluated on all its trajectories, and the linear probes and
        permutation reconstructions are added as columns. Default: ENV-unseen.h5 beside the dataset, when it
        exists.
    :param force: rerun rows whose result exists.
    :param plan: print, per table, how many (row, seed)s are recorded and which would run; run nothing.
    :param all: everything: collect what is missing, Tables I, II and III, Fig. 5, the figures and the
        report (resumable; env may be both).
    :param fig5_data: Fig. 5's dataset (Panda, 50 trajectories, 10 for test; collected when missing).
    :param fig5_trajectories: Fig. 5's training-trajectory counts.
    :param demo_data: demos: more datasets whose test trajectories are demonstrations too (each with its
        own representations), comma-separated.
    :param demos: demos: test trajectories per dataset.
    :param n_envs: PPO's parallel envs per imitation row. :param eval_episodes: episodes per evaluation
        during PPO. :param final_episodes: episodes of each row's final evaluation."""

    table: str = ""
    env: str = "panda"
    data: str | None = None
    out: str | None = None
    budget: str = "paper"
    steps: int | None = None
    imitation_steps: int | None = None
    seeds: tuple[int, ...] = (0, 1, 2)
    jobs: int = 2
    ppo_steps: int | None = None
    best_reward: str = "progress"
    policy_width: int = 0
    fig5_reward: str = "paper"
    rows: tuple[str, ...] = ()
    unseen_data: str | None = None
    force: bool = False
    plan: bool = False
    all: bool = False
    fig5_data: str = "data/panda-fig5.h5"
    fig5_trajectories: tuple[int, ...] = (8, 16, 24, 40)
    demo_data: tuple[str, ...] = ()
    demos: int = 5
    n_envs: int = 8
    eval_episodes: int = 40
    final_episodes: int = 100

    def __post_init__(self) -> None:
        if self.all:
            if self.table:
                raise TpilError("--all runs every table; drop --table")
            if self.env not in (*ENVS, "both"):
                raise TpilError(f"--env must be one of {', '.join(ENVS)} or both, got {self.env!r}")
            return self._check_numbers()
        if not self.table:
            raise TpilError(f"--table: give one of {', '.join(TABLES)}, or --all for everything")
        if self.table not in TABLES:
            raise TpilError(f"--table must be one of {', '.join(TABLES)}, got {self.table!r}")
        if self.env not in ENVS:
            raise TpilError(f"--env must be one of {', '.join(ENVS)}, got {self.env!r}")
        self._check_numbers()

    def _check_numbers(self) -> None:
        if self.budget not in BUDGETS:
            raise TpilError(f"--budget must be one of {', '.join(BUDGETS)}, got {self.budget!r}")
        for name in ("steps", "imitation_steps", "ppo_steps"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise TpilError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")
        if not self.seeds or any(s < 0 for s in self.seeds):
            raise TpilError(
                f"--seeds: expected comma-separated integers >= 0 such as 0,1,2, got {self.seeds}"
            )
        if not self.fig5_trajectories or min(self.fig5_trajectories) < 1:
            raise TpilError(f"--fig5-trajectories: counts must be at least 1, got {self.fig5_trajectories}")
        for name in ("n_envs", "eval_episodes", "final_episodes"):
            if getattr(self, name) < 1:
                raise TpilError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")
        if self.jobs < 1:
            raise TpilError(f"--jobs must be at least 1, got {self.jobs}")
        if self.policy_width < 0:
            raise TpilError(f"--policy-width must be 0 (the paper's) or more, got {self.policy_width}")

    @property
    def data_path(self) -> str:
        return self.data or f"data/{self.env}.h5"

    @property
    def out_dir(self) -> str:
        return self.out or ("results" if self.env == "panda" else f"results/{self.env}")

    @property
    def rep_steps(self) -> int:
        return self.steps if self.steps is not None else BUDGETS[self.budget]

    @property
    def imitation_rep_steps(self) -> int:
        return self.imitation_steps if self.imitation_steps is not None else self.rep_steps

    @property
    def ppo_budget(self) -> int:
        return self.ppo_steps or (50_000 if self.env == "blockworld" else 100_000)

    @property
    def unseen_path(self) -> str:
        """Table I's unseen-camera dataset: the one given (it must exist), else ENV-unseen.h5 beside the
        dataset if it exists, else none (the table then has no unseen column)."""
        if self.unseen_data is not None:
            if not Path(self.unseen_data).is_file():
                how = f"tpil collect {self.env} --rig unseen --test-fraction 0 --out {self.unseen_data}"
                raise TpilError(f"--unseen-data: {self.unseen_data} does not exist; collect it with `{how}`")
            return self.unseen_data
        default = Path(self.data_path).parent / f"{self.env}-unseen.h5"
        return str(default) if default.is_file() else ""

    def representation_table(self, overrides: tuple[tuple[str, Any], ...] = ()) -> ReproduceConfig:
        return ReproduceConfig(
            table=self.table, data=self.data_path, out=self.out_dir, steps=self.rep_steps, seeds=self.seeds,
            jobs=self.jobs, overrides=overrides, env=self.env, force=self.force,
            unseen=self.unseen_path if self.table == "1" else "",
        )  # fmt: skip


@dataclass(frozen=True)
class ReproduceConfig:
    """:param table: "1" or "2". :param data: dataset (Panda, 30 trajectories, 9 TPV). :param out: where
    runs and ``table<N>.json`` go. :param steps: optimizer steps per row (``budget`` picks a default).
    :param seeds: seeds per row. :param jobs: rows trained at once (each with ``cores / jobs`` threads).
    :param overrides: TrainConfig fields applied to every row. :param force: retrain runs that finished
    (by default a (row, seed) whose run holds ``train_summary.json`` with the same config is read, not
    retrained: an interrupted table resumes). :param unseen: Table I: a dataset of unseen cameras to
    evaluate every run on, with the probes (empty: no such column)."""

    table: str
    data: str
    out: str = "results"
    steps: int = 1500
    seeds: tuple[int, ...] = (0, 1, 2)
    jobs: int = 2
    overrides: tuple[tuple[str, Any], ...] = ()
    env: str = "panda"
    force: bool = False
    unseen: str = ""


RESULT_KEYS = ("alignment_error", "cycle_error", "kendall_tau", "train_seconds")
PROBE_COLUMNS = ("v_to_camera_accuracy", "h_to_camera_accuracy", "h_to_time_r2", "v_to_time_r2",
                 "recon_mse", "view_swap_mse", "time_swap_mse")  # fmt: skip
UNSEEN_KEYS = ("unseen_alignment_error", "probes", "unseen_probes")
NOT_THE_RESULT = (
    "out",
    "threads",
    "device",
    "stream",
    "val_data",
)  # fields that do not change a run's numbers


def fingerprint(kw: dict[str, Any]) -> dict[str, Any]:
    """The TrainConfig fields that decide a run's numbers, with the precision and layout this machine
    resolves them to (a run, and a table's record of it, is reused only for exactly these)."""
    from tpil.train import TrainConfig

    return {k: v for k, v in vars(TrainConfig(**kw).resolved()).items() if k not in NOT_THE_RESULT}


def finished_run(kw: dict[str, Any]) -> dict[str, Any] | None:
    """The result of a finished run at ``kw["out"]`` with exactly these TrainConfig fields, or None."""
    from tpil.train import TrainConfig

    run = Path(kw["out"])
    if not (run / "train_summary.json").exists() or not (run / "config.json").exists():
        return None
    try:
        saved = vars(TrainConfig.from_dict(json.loads((run / "config.json").read_text())["train"]))
        summary = json.loads((run / "train_summary.json").read_text())
    except (json.JSONDecodeError, KeyError, TypeError, TpilError):
        return None
    want = fingerprint(kw)  # runs record the precision and layout they trained with
    if {k: saved.get(k) for k in want} != want:
        return None
    return {k: summary[k] for k in RESULT_KEYS}


def _evaluation(run: Path, data: str | None, split: str) -> dict[str, Any]:
    """``evaluate_run(run, data, split, probes=True)``, read back from the run when it was made for these
    weights (an interrupted table does not evaluate twice)."""
    from tpil.evaluate import evaluate_run, result_path

    path = result_path(run, data, split)
    weights = run / ckpt.WEIGHTS
    if path.exists() and path.stat().st_mtime >= weights.stat().st_mtime:
        try:
            old = json.loads(path.read_text())
            if "probes" in old and old.get("frames") is None:
                return old
        except json.JSONDecodeError:
            pass
    return evaluate_run(run, data=data, split=split, probes=True, device="auto")


def _probe_columns(probes: dict[str, Any]) -> dict[str, float]:
    """The probe columns, NaN where a model has no such value (no ``v``; JSON keeps NaN as null)."""
    return {k: float("nan") if probes.get(k) is None else float(probes[k]) for k in PROBE_COLUMNS}


def unseen_columns(run: Path, unseen: str) -> dict[str, Any]:
    """Table I beyond the paper: the run on the unseen cameras, and the probes on both datasets."""
    rig, other = _evaluation(run, None, "test"), _evaluation(run, unseen, "all")
    return {"unseen_alignment_error": other["alignment_error"], "probes": _probe_columns(rig["probes"]),
            "unseen_probes": _probe_columns(other["probes"])}  # fmt: skip


def _run_one(job: Job, unseen: str = "") -> tuple[str, int, dict[str, Any]]:
    """Train one (row, seed) (in a worker process) and, with ``unseen``, evaluate it there too."""
    from tpil.train import TrainConfig, train

    row, seed, kw = job
    res = train(TrainConfig(**kw), overwrite=True, progress=False)
    out = {k: res[k] for k in RESULT_KEYS}
    if unseen:
        out |= unseen_columns(Path(kw["out"]), unseen)
    return row, seed, out


Job = tuple[str, int, dict[str, Any]]  # (row, seed, TrainConfig fields)


def _table_rows(table: str) -> dict[str, tuple[str, dict[str, Any]]]:
    if table == "1":
        return TABLE1_ROWS
    if table == "2":
        return {k: (slug, {"model": "dual-ae", "v_dim": 8, **v}) for k, (slug, v) in TABLE2_ROWS.items()}
    raise TpilError(f"--table must be 1 or 2 for representation tables, got {table!r}")


def _jobs(cfg: ReproduceConfig) -> list[Job]:
    """Every (row, seed) of the table, with the TrainConfig fields of its run."""
    threads = max(1, (os.cpu_count() or 1) // max(1, cfg.jobs))
    base = {
        "data": cfg.data,
        "steps": cfg.steps,
        "threads": threads,
        "eval_every": cfg.steps,
        **dict(cfg.overrides),
    }
    jobs = []
    for row, (slug, kw) in _table_rows(cfg.table).items():
        for seed in cfg.seeds:
            out = str(Path(cfg.out) / f"table{cfg.table}" / f"{slug}-s{seed}")
            jobs.append((row, seed, {**base, **kw, "seed": seed, "out": out}))
    return jobs


Results = dict[str, dict[int, dict[str, Any]]]  # row -> seed -> result


def _records(path: Path) -> Results:
    """Every seed's record in an existing table JSON (``seed_results``), NaN restored."""
    try:
        rows = json.loads(path.read_text())["rows"] if path.exists() else []
    except (json.JSONDecodeError, KeyError, TypeError):
        return {}
    out: Results = {}
    for r in rows:
        for seed, rec in (r.get("seed_results") or {}).items():
            for key in ("probes", "unseen_probes"):
                if key in rec:
                    rec[key] = _probe_columns(rec[key])
            out.setdefault(r["row"], {})[int(seed)] = rec
    return out


def _sibling_records(cfg: ReproduceConfig) -> list[dict[str, Any]]:
    """Every seed record of the other representation tables in ``cfg.out``."""
    other = [t for t in ("1", "2") if t != cfg.table]
    return [rec for t in other for seeds in _records(Path(cfg.out) / f"table{t}.json").values()
            for rec in seeds.values()]  # fmt: skip


def _source(cfg: ReproduceConfig, records: Results, job: Job) -> tuple[str, dict[str, Any] | None]:
    """Where a (row, seed)'s result comes from, measuring nothing: "finished before" (its run folder, with
    the table's record when that holds the unseen-camera columns for this dataset), "recorded in the
    table" or "recorded by another table" (a record of a run with the same fingerprint: run folders
    deleted, or another machine; Table II's full loss is Table I's ours 8-d v), or "" (to be trained)."""
    row, seed, kw = job
    want = fingerprint(kw)
    rec = records.get(row, {}).get(seed)
    if rec is not None and rec.get("config") != want:
        rec = None
    has_unseen = rec is not None and rec.get("unseen_data") == cfg.unseen and "unseen_probes" in rec
    if finished_run(kw) is not None:
        return "finished before", rec if has_unseen else None
    if rec is not None and (has_unseen or not cfg.unseen):
        return "recorded in the table", rec
    if not cfg.unseen:
        other = next((r for r in _sibling_records(cfg) if r.get("config") == want), None)
        if other is not None:
            return "recorded by another table", {
                k: v for k, v in other.items() if k not in (*UNSEEN_KEYS, "unseen_data")
            }
    return "", None


def _reuse(cfg: ReproduceConfig, records: Results, job: Job) -> tuple[dict[str, Any] | None, str]:
    """A finished (row, seed)'s result and where it came from (:func:`_source`), or (None, "") when it
    must be trained. A finished run's unseen-camera columns are measured when no record has them."""
    how, rec = _source(cfg, records, job)
    if how != "finished before":
        return rec, how
    old = finished_run(job[2])
    assert old is not None
    if cfg.unseen:
        old |= {k: rec[k] for k in UNSEEN_KEYS} if rec else unseen_columns(Path(job[2]["out"]), cfg.unseen)
    return old, how


def pending(cfg: ReproduceConfig) -> list[tuple[str, int]]:
    """The (row, seed)s of the table that :func:`reproduce` would train now (``--plan``)."""
    records = {} if cfg.force else _records(Path(cfg.out) / f"table{cfg.table}.json")
    jobs = _jobs(cfg)
    return [(j[0], j[1]) for j in jobs if cfg.force or not _source(cfg, records, j)[0]]


def _run_jobs(cfg: ReproduceConfig, jobs: list[Job], keep: Callable[[str, int, dict[str, Any]], None],
              on_row: Callable[[bool], None] | None) -> None:  # fmt: skip
    """Reuse finished (row, seed)s, train the others (``cfg.jobs`` at once); ``keep`` each result."""
    records = {} if cfg.force else _records(Path(cfg.out) / f"table{cfg.table}.json")
    todo = []
    for job in jobs:
        old, how = (None, "") if cfg.force else _reuse(cfg, records, job)
        if old is None:
            todo.append(job)
            continue
        keep(job[0], job[1], old)
        print(f"  {job[0]:<32} seed {job[1]}: alignment {old['alignment_error']:.4f} ({how})", flush=True)
        if on_row:
            on_row(True)
    done: Iterator[tuple[str, int, dict[str, Any]]]
    pool = None
    work = partial(_run_one, unseen=cfg.unseen)
    if cfg.jobs <= 1:
        done = map(work, todo)
    else:  # spawn, not fork: forking a process that has run torch's thread pools can deadlock
        pool = ProcessPoolExecutor(max_workers=cfg.jobs, mp_context=multiprocessing.get_context("spawn"))
        done = pool.map(work, todo)
    for row, seed, res in done:
        keep(row, seed, res)
        extra = f", unseen cameras {res['unseen_alignment_error']:.4f}" if cfg.unseen else ""
        print(f"  {row:<32} seed {seed}: alignment {res['alignment_error']:.4f}{extra}", flush=True)
        if on_row:
            on_row(False)
    if pool is not None:
        pool.shutdown()


def _spread(values: list[float]) -> dict[str, float]:
    return {"mean": float(np.mean(values)), "std": float(np.std(values))}


def _table(cfg: ReproduceConfig, results: Results, jobs: list[Job], wall: float) -> dict[str, Any]:
    """The table of every (row, seed) in ``results`` (rows with none yet are left out): means over the
    seeds a row has, each seed's record with the fingerprint of its run."""
    paper = PAPER_TABLE1 if cfg.table == "1" else PAPER_TABLE2
    configs = {(row, seed): fingerprint(kw) for row, seed, kw in jobs}
    table = []
    for row in _table_rows(cfg.table):
        seeds = [s for s in cfg.seeds if s in results.get(row, {})]
        if not seeds:
            continue
        per = [results[row][s] for s in seeds]
        errs = [r["alignment_error"] for r in per]
        ref = paper[row]
        col = ref if not isinstance(ref, tuple) else ref[0] if cfg.env == "blockworld" else ref[1]
        mean = float(np.mean(errs))
        entry: dict[str, Any] = {"row": row, "seeds": seeds, "alignment_error_mean": mean,
                                 "alignment_error_std": float(np.std(errs)), "per_seed": errs, "paper": col,
                                 "train_seconds_per_seed": [r["train_seconds"] for r in per]}  # fmt: skip
        if cfg.unseen and all("unseen_probes" in r for r in per):
            unseen = [r["unseen_alignment_error"] for r in per]
            entry |= {
                "unseen_alignment_error_mean": float(np.mean(unseen)),
                "unseen_alignment_error_std": float(np.std(unseen)),
                "unseen_per_seed": unseen,
                "unseen_over_rig": float(np.mean(unseen) / mean),
                "probes": {k: _spread([r["probes"][k] for r in per]) for k in PROBE_COLUMNS},
                "unseen_probes": {k: _spread([r["unseen_probes"][k] for r in per]) for k in PROBE_COLUMNS},
            }
        extra = {"unseen_data": cfg.unseen} if cfg.unseen else {}
        entry["seed_results"] = {
            str(s): {**{k: v for k, v in results[row][s].items() if k in (*RESULT_KEYS, *UNSEEN_KEYS)},
                     **extra, "config": configs[(row, s)]}
            for s in seeds
        }  # fmt: skip
        table.append(entry)
    return {
        "table": cfg.table,
        "env": cfg.env,
        "paper_column": "Minecraft" if cfg.env == "blockworld" and cfg.table == "1" else "Panda",
        "data": cfg.data,
        "steps": cfg.steps,
        "seeds": list(cfg.seeds),
        "overrides": dict(cfg.overrides),
        "unseen_data": cfg.unseen or None,
        "complete": len(table) == len(_table_rows(cfg.table))
        and all(len(r["seeds"]) == len(cfg.seeds) for r in table),
        "wall_seconds": wall,
        "rows": table,
    }


def reproduce(cfg: ReproduceConfig, on_row: Callable[[bool], None] | None = None) -> dict[str, Any]:
    """Train and evaluate every (row, seed) of Table I or II; ``on_row(skipped)`` after each one. The table's
    JSON is rewritten as each (row, seed) finishes and keeps each seed's record, so an interrupted table,
    or one whose run folders are gone, resumes without retraining what it holds."""
    _table_rows(cfg.table)
    if not Path(cfg.data).exists():
        raise TpilError(
            f"--data: {cfg.data} does not exist; collect it with `tpil collect panda --out {cfg.data}`"
        )
    t0 = time.perf_counter()
    path = Path(cfg.out) / f"table{cfg.table}.json"
    jobs = _jobs(cfg)
    results: Results = {}

    def keep(row: str, seed: int, res: dict[str, Any]) -> None:
        results.setdefault(row, {})[seed] = res
        ckpt.write_json(path, _table(cfg, results, jobs, time.perf_counter() - t0))  # atomic: temp, rename

    _run_jobs(cfg, jobs, keep, on_row)
    summary = _table(cfg, results, jobs, time.perf_counter() - t0)
    ckpt.write_json(path, summary)
    return summary


def format_markdown(summary: dict[str, Any]) -> str:
    n = len(summary["seeds"])
    unseen = bool(summary.get("unseen_data"))
    head = f"| row | ours (mean +- std over {n} seeds) | per seed | paper |"
    rule = "|---|---|---|---|"
    if unseen:
        head += (
            " unseen cameras | unseen / rig | v -> camera | h -> camera | h -> time R^2 | v-swap / recon |"
        )
        rule += "---|---|---|---|---|---|"
    lines = [head, rule]
    for r in summary["rows"]:
        seeds = ", ".join(f"{e:.4f}" for e in r["per_seed"])
        line = (f"| {r['row']} | {r['alignment_error_mean']:.4f} +- {r['alignment_error_std']:.4f} | {seeds} "
                f"| {r['paper']:.4f} |")  # fmt: skip
        if unseen and "probes" in r:
            p = {
                k: float("nan") if v["mean"] is None else v["mean"] for k, v in r["probes"].items()
            }  # JSON null
            ratio = p["view_swap_mse"] / p["recon_mse"] if p["recon_mse"] == p["recon_mse"] else float("nan")
            line += (f" {r['unseen_alignment_error_mean']:.4f} +- {r['unseen_alignment_error_std']:.4f} "
                     f"| {r['unseen_over_rig']:.2f}x | {_cell(p['v_to_camera_accuracy'])} "
                     f"| {_cell(p['h_to_camera_accuracy'])} | {_cell(p['h_to_time_r2'])} "
                     f"| {_cell(ratio, 2)} |")  # fmt: skip
        lines.append(line)
    return "\n".join(lines)


def _cell(x: float, digits: int = 3) -> str:
    return "-" if x != x else f"{x:.{digits}f}"  # nan: the model has no v (or no decoder)


def with_steps(cfg: ReproduceConfig, budget: str | None, steps: int | None) -> ReproduceConfig:
    if steps is not None:
        return replace(cfg, steps=steps)
    if budget is not None:
        if budget not in BUDGETS:
            raise TpilError(f"--budget must be one of {', '.join(BUDGETS)}, got {budget!r}")
        return replace(cfg, steps=BUDGETS[budget])
    return cfg
