"""Tables I and II: every (row, seed) trained and evaluated with the same data, budget and seeds,
ours next to the paper's numbers. A (row, seed) is read back, not retrained, from its finished run or from
the table's JSON record of a run with the same fingerprint."""

from __future__ import annotations

import json
import multiprocessing
import os
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import MISSING, fields
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from tpil import checkpoint as ckpt
from tpil.errors import TpilError
from tpil.evaluate import evaluate_run, result_path
from tpil.reproduce.command import ReproduceConfig
from tpil.reproduce.ledger import Ledger, Records, bare, shard_of
from tpil.reproduce.rows import (
    PAPER_TABLE1,
    PAPER_TABLE2,
    TABLE1_ROWS,
    TABLE2_ROWS,
)
from tpil.train import TrainConfig, train

RESULT_KEYS = ("alignment_error", "cycle_error", "kendall_tau", "train_seconds")


PROBE_COLUMNS = ("v_to_camera_accuracy", "h_to_camera_accuracy", "h_camera_share", "h_to_time_r2",
                 "v_to_time_r2", "recon_mse", "view_swap_mse", "time_swap_mse")  # fmt: skip


UNSEEN_KEYS = ("unseen_alignment_error", "probes", "unseen_probes")
OFF_PATH_KEYS = ("decay_spearman", "decay_ceiling", "false_match_rate")
KEPT = (*RESULT_KEYS, *UNSEEN_KEYS, "off_path")  # what a (row, seed) record keeps


NOT_THE_RESULT = (
    "out",
    "threads",
    "device",
    "stream",
    "val_data",
)  # fields that do not change a run's numbers


def fingerprint(kw: dict[str, Any]) -> dict[str, Any]:
    """The TrainConfig fields that decide a run's numbers, with the precision and layout this machine
    resolves them to (a run, and a table's record of it, is reused only for exactly these), less those at
    their default (:func:`normal`)."""
    return normal({k: v for k, v in vars(TrainConfig(**kw).resolved()).items() if k not in NOT_THE_RESULT})


def normal(fp: Any) -> Any:
    """A fingerprint without the fields at TrainConfig's default: a record made before a field existed
    (which then behaved as its default) matches one made after, and a record that holds every field
    matches one that does not."""
    if not isinstance(fp, dict):
        return fp
    defaults = {f.name: f.default for f in fields(TrainConfig) if f.default is not MISSING}
    return {k: v for k, v in fp.items() if k not in defaults or defaults[k] != v}


def finished_run(kw: dict[str, Any]) -> dict[str, Any] | None:
    """The result of a finished run at ``kw["out"]`` with exactly these TrainConfig fields, or None."""
    run = Path(kw["out"])
    if not (run / "train_summary.json").exists() or not (run / "config.json").exists():
        return None
    try:
        saved = vars(TrainConfig.from_dict(json.loads((run / "config.json").read_text())["train"]))
        summary = json.loads((run / "train_summary.json").read_text())
    except (json.JSONDecodeError, KeyError, TypeError, TpilError):
        return None
    want = fingerprint(kw)  # runs record the precision and layout they trained with
    if normal({k: v for k, v in saved.items() if k not in NOT_THE_RESULT}) != want:
        return None
    return {k: summary[k] for k in RESULT_KEYS}


def _evaluation(run: Path, data: str | None, split: str) -> dict[str, Any]:
    """``evaluate_run(run, data, split, probes=True)``, read back from the run when it was made for these
    weights (an interrupted table does not evaluate twice)."""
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


def off_path_columns(run: Path) -> dict[str, Any] | None:
    """Table I beyond the paper: the off-path probe of the run on its dataset's test trajectories (decay,
    its ceiling, false matches; :mod:`tpil.offpath`), or None where the env cannot place its hand."""
    from tpil.evaluate import embed_frames, run_dataset
    from tpil.models import load
    from tpil.offpath import off_path_probe

    model, config = load(run, "cpu")
    probe = off_path_probe(model, run_dataset(run, config), embed_frames)
    return None if probe is None else {k: probe[k] for k in OFF_PATH_KEYS}


Job = tuple[str, int, dict[str, Any]]  # (row, seed, TrainConfig fields)


def _run_one(job: Job, unseen: str = "") -> tuple[str, int, dict[str, Any]]:
    """Train one (row, seed) (in a worker process) and, with ``unseen``, evaluate it there too."""
    row, seed, kw = job
    res = train(TrainConfig(**kw), overwrite=True, progress=False)
    out = {k: res[k] for k in RESULT_KEYS} | {"off_path": off_path_columns(Path(kw["out"]))}
    if unseen:
        out |= unseen_columns(Path(kw["out"]), unseen)
    return row, seed, out


def table_rows(table: str, only: tuple[str, ...] = ()) -> dict[str, tuple[str, dict[str, Any]]]:
    """Row name -> (slug, TrainConfig fields) of Table I or II; ``only``: these slugs (all when empty)."""
    if table == "1":
        rows = TABLE1_ROWS
    elif table == "2":
        rows = {k: (slug, {"model": "dual-ae", "v_dim": 8, **v}) for k, (slug, v) in TABLE2_ROWS.items()}
    else:
        raise TpilError(f"--table must be 1 or 2 for representation tables, got {table!r}")
    return {k: v for k, v in rows.items() if not only or v[0] in only}


def _jobs(cfg: ReproduceConfig) -> list[Job]:
    """Every (row, seed) of the table, with the TrainConfig fields of its run."""
    threads = max(1, len(os.sched_getaffinity(0)) // max(1, cfg.jobs))  # a job's cores (SLURM, taskset)
    base = {
        "data": cfg.data_path,
        "steps": cfg.rep_steps,
        "threads": threads,
        "eval_every": cfg.rep_steps,
        **dict(cfg.overrides()),
    }
    jobs = []
    for row, (slug, kw) in table_rows(cfg.table, cfg.rows).items():
        for seed in cfg.seeds:
            out = str(Path(cfg.out_dir) / f"table{cfg.table}" / f"{slug}-s{seed}")
            jobs.append((row, seed, {**base, **kw, "seed": seed, "out": out}))
    return jobs


Results = Records  # row -> seed -> result


def _legacy(path: Path) -> Callable[[], Records]:
    """The records of an existing table JSON (``seed_results``), NaN restored; their fingerprint is the
    config they record."""

    def read() -> Records:
        try:
            rows = json.loads(path.read_text())["rows"] if path.exists() else []
        except (json.JSONDecodeError, KeyError, TypeError):
            return {}
        out: Records = {}
        for r in rows:
            for seed, rec in (r.get("seed_results") or {}).items():
                fp = normal(rec.get("config"))
                rec = {**_restore(rec), "row": r["row"], "seed": int(seed), "fingerprint": fp}
                out.setdefault(r["row"], {})[int(seed)] = rec
        return out

    return read


def _restore(rec: dict[str, Any]) -> dict[str, Any]:
    """A record as measured: the probes' NaN (null in JSON) back, its fingerprint :func:`normal`."""
    rec = {**rec, **{k: _probe_columns(rec[k]) for k in ("probes", "unseen_probes") if k in rec}}
    return {**rec, "fingerprint": normal(rec["fingerprint"])} if "fingerprint" in rec else rec


def ledger(out: str | Path, table: str) -> Ledger:
    """The records of representation table ``table`` in results folder ``out``."""
    return Ledger(out, f"table{table}", legacy=_legacy(Path(out) / f"table{table}.json"), restore=_restore)


def _source(cfg: ReproduceConfig, book: Ledger, job: Job) -> tuple[str, dict[str, Any] | None]:
    """Where a (row, seed)'s result comes from, measuring nothing: "finished before" (its run folder, with
    the table's record when that holds the unseen-camera columns for this dataset), "recorded in the
    table" or "recorded by another table" (a record of a run with the same fingerprint: run folders
    deleted, or another machine; Table II's full loss is Table I's ours 8-d v), or "" (to be trained)."""
    row, seed, kw = job
    want, unseen = fingerprint(kw), cfg.unseen
    rec = book.get(row, seed, want)
    has_unseen = rec is not None and rec.get("unseen_data") == unseen and "unseen_probes" in rec
    if finished_run(kw) is not None:
        return "finished before", rec if has_unseen else None
    if rec is not None and (has_unseen or not unseen):
        return "recorded in the table", rec
    if not unseen:
        others = [r for t in ("1", "2") if t != cfg.table
                  for seeds in ledger(cfg.out_dir, t).records().values() for r in seeds.values()]  # fmt: skip
        other = next((r for r in others if r.get("fingerprint") == want), None)
        if other is not None:
            return "recorded by another table", {
                k: v for k, v in bare(other).items() if k not in (*UNSEEN_KEYS, "unseen_data")
            }
    return "", None


def _reuse(cfg: ReproduceConfig, book: Ledger, job: Job) -> tuple[dict[str, Any] | None, str]:
    """A finished (row, seed)'s result and where it came from (:func:`_source`), or (None, "") when it
    must be trained. A finished run's unseen-camera columns are measured when no record has them."""
    how, rec = _source(cfg, book, job)
    if how != "finished before":
        return rec, how
    old = finished_run(job[2])
    assert old is not None
    if cfg.unseen:
        old |= {k: rec[k] for k in UNSEEN_KEYS} if rec else unseen_columns(Path(job[2]["out"]), cfg.unseen)
    old["off_path"] = rec["off_path"] if rec and "off_path" in rec else off_path_columns(Path(job[2]["out"]))
    return old, how


def pending(cfg: ReproduceConfig) -> list[tuple[str, int]]:
    """The (row, seed)s of the table that :func:`reproduce` would train now (``--plan``; all shards)."""
    book = ledger(cfg.out_dir, cfg.table)
    return [(j[0], j[1]) for j in _jobs(cfg) if cfg.force or not _source(cfg, book, j)[0]]


def _run_jobs(cfg: ReproduceConfig, jobs: list[Job], keep: Callable[[str, int, dict[str, Any]], None],
              on_row: Callable[[bool], None] | None) -> None:  # fmt: skip
    """Reuse finished (row, seed)s, train this shard's share of the others (``cfg.jobs`` at once), each
    claimed in the ledger first; ``keep`` each result."""
    book = ledger(cfg.out_dir, cfg.table)
    todo = []
    for job in jobs:
        old, how = (None, "") if cfg.force else _reuse(cfg, book, job)
        if old is None:
            todo.append(job)
            continue
        keep(job[0], job[1], old)
        print(f"  {job[0]:<32} seed {job[1]}: alignment {old['alignment_error']:.4f} ({how})", flush=True)
        if on_row:
            on_row(True)
    mine = []
    for job in shard_of(todo, cfg.shard):
        if book.acquire(job[0], job[1]):
            mine.append(job)
        else:
            print(f"  {job[0]:<32} seed {job[1]}: claimed by another process, skipped", flush=True)
    done: Iterator[tuple[str, int, dict[str, Any]]]
    pool = None
    work = partial(_run_one, unseen=cfg.unseen)
    try:
        if cfg.jobs <= 1:
            done = map(work, mine)
        else:  # spawn, not fork: forking a process that has run torch's thread pools can deadlock
            pool = ProcessPoolExecutor(max_workers=cfg.jobs, mp_context=multiprocessing.get_context("spawn"))
            done = pool.map(work, mine)
        for row, seed, res in done:
            keep(row, seed, res)
            book.release(row, seed)
            extra = f", unseen cameras {res['unseen_alignment_error']:.4f}" if cfg.unseen else ""
            print(f"  {row:<32} seed {seed}: alignment {res['alignment_error']:.4f}{extra}", flush=True)
            if on_row:
                on_row(False)
    finally:
        if pool is not None:
            pool.shutdown()
        for row, seed, _ in mine:
            book.release(row, seed)


def _spread(values: list[float]) -> dict[str, float]:
    return {"mean": float(np.mean(values)), "std": float(np.std(values))}


def _table(cfg: ReproduceConfig, results: Results, jobs: list[Job], wall: float) -> dict[str, Any]:
    """The table of every (row, seed) in ``results`` (rows with none yet are left out): means over the
    seeds a row has, each seed's record with the fingerprint of its run."""
    paper = PAPER_TABLE1 if cfg.table == "1" else PAPER_TABLE2
    configs = {(row, seed): fingerprint(kw) for row, seed, kw in jobs}
    table = []
    for row in table_rows(cfg.table, cfg.rows):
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
        if all(r.get("off_path") for r in per):
            entry["off_path"] = {k: _spread([r["off_path"][k] for r in per]) for k in OFF_PATH_KEYS
                                 if all(r["off_path"][k] is not None for r in per)}  # fmt: skip
        extra = {"unseen_data": cfg.unseen} if cfg.unseen else {}
        entry["seed_results"] = {
            str(s): {**{k: results[row][s][k] for k in KEPT if k in results[row][s]},
                     **extra, "config": configs[(row, s)]}
            for s in seeds
        }  # fmt: skip
        table.append(entry)
    return {
        "table": cfg.table,
        "env": cfg.env,
        "paper_column": "Minecraft" if cfg.env == "blockworld" and cfg.table == "1" else "Panda",
        "data": cfg.data_path,
        "steps": cfg.rep_steps,
        "seeds": list(cfg.seeds),
        "overrides": dict(cfg.overrides()),
        "unseen_data": cfg.unseen or None,
        "complete": len(table) == len(table_rows(cfg.table, cfg.rows))
        and all(len(r["seeds"]) == len(cfg.seeds) for r in table),
        "wall_seconds": wall,
        "rows": table,
    }


def _merge_shards(cfg: ReproduceConfig, book: Ledger, jobs: list[Job], results: Results) -> None:
    """Add to ``results`` the (row, seed)s other processes (shards) recorded in the ledger meanwhile."""
    for row, seed, kw in jobs:
        if seed not in results.get(row, {}):
            rec = book.get(row, seed, fingerprint(kw))
            if rec is not None and (not cfg.unseen or rec.get("unseen_data") == cfg.unseen):
                results.setdefault(row, {})[seed] = rec


def reproduce(cfg: ReproduceConfig, on_row: Callable[[bool], None] | None = None) -> dict[str, Any]:
    """Train and evaluate every (row, seed) of Table I or II; ``on_row(skipped)`` after each one. The table's
    JSON is rewritten as each (row, seed) finishes and keeps each seed's record, so an interrupted table,
    or one whose run folders are gone, resumes without retraining what it holds."""
    table_rows(cfg.table, cfg.rows)
    _ = cfg.unseen  # a missing --unseen-data is refused before any work
    data = cfg.data_path
    if not Path(data).exists():
        raise TpilError(f"--data: {data} does not exist; collect it with `tpil collect panda --out {data}`")
    t0 = time.perf_counter()
    path = Path(cfg.out_dir) / f"table{cfg.table}.json"
    jobs = _jobs(cfg)
    results: Results = {}

    book = ledger(cfg.out_dir, cfg.table)
    configs = {(row, seed): fingerprint(kw) for row, seed, kw in jobs}

    def keep(row: str, seed: int, res: dict[str, Any]) -> None:
        extra = {"unseen_data": cfg.unseen} if cfg.unseen else {}
        kept = {k: res[k] for k in KEPT if k in res} | extra  # one order, however it was made
        results.setdefault(row, {})[seed] = book.put(row, seed, configs[(row, seed)], kept)
        _merge_shards(cfg, book, jobs, results)
        ckpt.write_json(path, _table(cfg, results, jobs, time.perf_counter() - t0))  # atomic: temp, rename

    _run_jobs(cfg, jobs, keep, on_row)
    _merge_shards(cfg, book, jobs, results)
    summary = _table(cfg, results, jobs, time.perf_counter() - t0)
    ckpt.write_json(path, summary)
    return summary
