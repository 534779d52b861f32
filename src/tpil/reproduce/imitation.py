"""``tpil reproduce --table 3 | ladder | fig5``: the imitation tables, row by row, resumable.

Every row is declared once, in :mod:`tpil.reproduce.rows`: its name, the representation it uses (by name), the
demonstration, the reward and the observation. Each (row, PPO seed) writes its own ``imitate.json`` as
soon as it finishes and is skipped when that file exists (``--force`` reruns it), so an interrupted
reproduction loses at most the row in progress. The table's JSON is rewritten after every row.

- ``ladder``: PPO on the env's true dense reward with three observations (privileged state, ours' ``h``,
  multi-view TCN's ``h``): success against env steps; tells a task PPO cannot learn from a reward that
  does not teach it.
- ``3``: the paper's Table III, plus the env-reward ceiling and the best non-paper rewards.
- ``fig5``: ours (third-person) success against the number of training trajectories (the paper's Fig. 5).
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from tpil import checkpoint as ckpt
from tpil.data.dataset import open_dataset
from tpil.data.subset import write_subset
from tpil.envs import ENV_IDS
from tpil.errors import TpilError
from tpil.reproduce.command import ReproduceConfig
from tpil.reproduce.fingerprints import FINGERPRINT, check_fingerprint, fingerprint
from tpil.reproduce.ledger import Ledger, Record, Records, shard_of
from tpil.reproduce.rows import (
    PAPER_TABLE3,
    REPRESENTATIONS,
    Row,
    default_obs,
    ladder_rows,
    table3_rows,
)
from tpil.reproduce.seeds import seed_record, summarise_rows
from tpil.rl.config import PRESETS, ImitateConfig
from tpil.rl.envs import episode_length, evaluate_random
from tpil.rl.imitate import imitate
from tpil.train import TrainConfig, train


def representation(cfg: ReproduceConfig, name: str, data: str | None = None, tag: str = "",
                   out: str | Path | None = None) -> str:  # fmt: skip
    """The run of representation ``name`` (trained here once when missing, its fingerprint beside it) in
    ``OUT/reps``, ``out`` the results folder unless given (Fig. 5 keeps its own in ``out/fig5``); a kept one
    whose fingerprint says it was made otherwise is refused."""
    model, v_dim = REPRESENTATIONS[name]
    steps = cfg.imitation_rep_steps
    path = Path(out if out is not None else cfg.out_dir) / "reps" / f"{name}{tag}-{steps}"
    compute = {"precision": "fp32", "channels_last": "off"}  # what Table III was measured with, any CPU
    tc = TrainConfig(
        data=data or cfg.data_path, out=str(path), model=model, v_dim=v_dim, steps=steps, seed=0,
        eval_every=steps, **{**compute, **dict(cfg.overrides())},
    )  # fmt: skip
    want = fingerprint(tc.data, tc)
    if (path / "model.safetensors").exists() and (path / "train_summary.json").exists():
        check_fingerprint(path, want)  # a kept one made from other data or settings is refused
        return str(path)
    print(f"  training representation {name}{tag} ({steps} steps) -> {path}", flush=True)
    train(tc, overwrite=True, progress=False)
    ckpt.write_json(path / FINGERPRINT, want)
    return str(path)


def _where(row: Row, folder: Path) -> tuple[Path, str]:
    """The folder and slug holding ``row``'s runs (a ``same_as`` row reads the ladder's)."""
    if row.same_as:
        return folder.parent / "tableladder", row.same_as
    return folder, row.slug


def _fingerprint(cfg: ReproduceConfig) -> dict[str, int]:
    """What an imitation record was made with: the PPO and representation budgets."""
    return {"ppo_steps": cfg.ppo_budget, "rep_steps": cfg.imitation_rep_steps}


def _result_file(folder: Path, slug: str, seed: int) -> Path:
    return folder / f"{slug}-s{seed}" / ("random.json" if slug == "random" else "imitate.json")


def book(cfg: ReproduceConfig, folder: Path) -> Ledger:
    """The records of the table whose runs are in ``folder`` (``out/table3``, ``out/tableladder``,
    ``out/fig5``): a finished run folder counts whatever call made it; the table's JSON only when made
    with this call's budgets."""
    fp = _fingerprint(cfg)

    def from_run(slug: str, seed: int) -> Record | None:
        f = _result_file(folder, slug, seed)
        return {**seed_record(json.loads(f.read_text())), "fingerprint": fp} if f.exists() else None

    def legacy() -> Records:
        return {slug: {k: {**rec, "row": slug, "seed": k, "fingerprint": fp} for k, rec in seeds.items()}
                for slug, seeds in _recorded(cfg, folder)[0].items()}  # fmt: skip

    return Ledger(cfg.out_dir, folder.name, legacy=legacy, from_run=from_run)


def _collect(cfg: ReproduceConfig, rows: list[Row], folder: Path) -> tuple[Records, dict[str, Any]]:
    """Every (row, seed) record of ``rows``: the runs in ``folder``, whichever call wrote them, then the
    ledger's and the table JSON's (run folders deleted, or run on another machine; a same_as row has the
    ladder's); and that JSON's rows without per-seed records (one read of it for both)."""
    found: Records = {}
    fp = _fingerprint(cfg)
    for row in rows:
        name = "random.json" if row.rep is None else "imitate.json"
        where, slug = _where(row, folder)
        for run_slug, seed, result in _seed_runs(where, slug, name):
            if run_slug == slug:
                found.setdefault(row.slug, {})[seed] = seed_record(result)
        for k, rec in book(cfg, where).bare_records(lambda r, s: fp).get(slug, {}).items():
            found.setdefault(row.slug, {}).setdefault(k, rec)
    kept = _recorded(cfg, folder)[1]
    return {row.slug: dict(sorted(found[row.slug].items())) for row in rows if row.slug in found}, kept


def _seed_runs(folder: Path, pattern: str, name: str) -> list[tuple[str, int, dict[str, Any]]]:
    """(slug, seed, result) of every finished run ``folder/SLUG-sSEED/name`` whose slug matches the glob
    ``pattern``."""
    runs = []
    for f in sorted(folder.glob(f"{pattern}-s*/{name}")):
        slug, _, seed = f.parent.name.rpartition("-s")
        if seed.isdigit():
            runs.append((slug, int(seed), json.loads(f.read_text())))
    return runs


def _recorded(cfg: ReproduceConfig, folder: Path) -> tuple[Records, dict[str, Any]]:
    """The table JSON's per-seed records, and its rows without them (written by an older version), when
    it was made with this call's budgets; empty when there is no such table."""
    path = folder.parent / f"{folder.name}.json"
    try:
        old = json.loads(path.read_text())
        if (old.get("ppo_steps"), old.get("rep_steps")) != (cfg.ppo_budget, cfg.imitation_rep_steps):
            return {}, {}
        records = {r["slug"]: {int(k): v for k, v in r["seed_results"].items()}
                   for r in old["rows"] if "seed_results" in r}  # fmt: skip
        return records, {r["slug"]: r for r in old["rows"] if "seed_results" not in r}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}, {}  # no table yet, or one this version cannot read: only the runs on disk count


def _record(cfg: ReproduceConfig, row: Row, seed: int, folder: Path) -> dict[str, Any] | None:
    """The (row, seed)'s record: its run folder, the ledger or the table's JSON (for a same_as row, the
    ladder's)."""
    where, slug = _where(row, folder)
    return book(cfg, where).get(slug, seed, _fingerprint(cfg))


def _done(cfg: ReproduceConfig, row: Row, seed: int, folder: Path) -> bool:
    return not cfg.force and _record(cfg, row, seed, folder) is not None


def _run_row(cfg: ReproduceConfig, row: Row, seed: int, folder: Path, run: str | None
             ) -> dict[str, Any] | None:  # fmt: skip
    """The (row, seed)'s result: recorded, or run now and recorded; None when another process (a shard)
    holds its claim."""
    where, slug = _where(row, folder)
    if _done(cfg, row, seed, folder):  # its run folder, or a record when that folder is gone
        return _record(cfg, row, seed, folder)
    ledger = book(cfg, where)
    if not ledger.acquire(slug, seed):
        print(f"  {row.name} seed {seed}: claimed by another process, skipped", flush=True)
        return None
    try:
        res = _run(cfg, row, seed, where / f"{slug}-s{seed}", run)
        ledger.put(slug, seed, _fingerprint(cfg), seed_record(res))
    finally:
        ledger.release(slug, seed)
    return res


def _run(cfg: ReproduceConfig, row: Row, seed: int, out: Path, run: str | None) -> dict[str, Any]:
    """One (row, seed) now: PPO from the row's demonstration, or the random policy's episodes."""
    if row.rep is None:
        with open_dataset(cfg.data_path) as ds:
            env_id, size = ds.env_id, ds.image_size
        base = ImitateConfig(run="-", seed=seed)
        res = evaluate_random(env_id, size, episode_length(env_id), cfg.final_episodes, seed + 20_000, base)
        out.mkdir(parents=True, exist_ok=True)
        ckpt.write_json(out / "random.json", res)
        return res
    assert run is not None, f"{row.slug} needs its representation"
    ic = ImitateConfig(
        run=run, demo=row.demo, demo_traj=row.demo_traj, steps=cfg.ppo_budget, reward=row.reward, obs=row.obs,
        policy_width=row.policy_width, seed=seed, out=str(out), n_envs=cfg.n_envs, vec=cfg.vec,
        eval_every=cfg.eval_every, eval_episodes=cfg.eval_episodes, final_episodes=cfg.final_episodes,
        check_episodes=cfg.check_episodes,
    )  # fmt: skip
    return imitate(ic, overwrite=True, progress=False)


def selected_rows(cfg: ReproduceConfig) -> tuple[list[Row], list[Row]]:
    """The rows this call runs (``--rows``), and the rows its table shows (Table III: every variant
    measured so far, both policies and both extra rewards)."""
    obs = default_obs(cfg.env)
    rows = ladder_rows() if cfg.table == "ladder" else table3_rows(cfg.best_reward, cfg.policy_width, obs)
    all_rows = rows
    if cfg.table == "3":
        seen: dict[str, Row] = {}
        for w in (0, 64, cfg.policy_width):
            for best in dict.fromkeys(
                (cfg.best_reward, str(PRESETS["default"]["reward"]), "progress", "cosine")
            ):
                for o in dict.fromkeys((obs, "h")):  # the env's default, and the paper's h recorded before
                    for r in table3_rows(best, w, o):
                        seen.setdefault(r.slug, r)
        all_rows = list(seen.values())
    if cfg.rows:
        unknown = sorted(set(cfg.rows) - {r.slug for r in rows})
        if unknown:
            raise TpilError(f"--rows: unknown {unknown}; this table's rows are {[r.slug for r in rows]}")
        rows = [r for r in rows if r.slug in cfg.rows]
    return rows, all_rows


def _fig5_tag(cfg: ReproduceConfig) -> str:
    """What Fig. 5's run names add for a reward other than the paper's and a policy width."""
    return ("" if cfg.fig5_reward == "paper" else f"-{cfg.fig5_reward}") + (
        f"-w{cfg.policy_width}" if cfg.policy_width else ""
    )


def _fig5_row(cfg: ReproduceConfig, n: int, traj: str) -> Row:
    slug = f"ours-tpv-n{n}{_fig5_tag(cfg)}-{traj}"
    return Row(f"ours (third-person), {n} training trajectories, {traj}", slug, "ours",
               reward=cfg.fig5_reward, policy_width=cfg.policy_width, demo_traj=traj)  # fmt: skip


def _fig5_demos(cfg: ReproduceConfig) -> list[str]:
    """Fig. 5's demonstrations: the first ``--fig5-demos`` of the test split (every count keeps it)."""
    with open_dataset(cfg.data_path) as ds:
        return ds.split_names("test")[: cfg.fig5_demos]


def _fig5_rows(cfg: ReproduceConfig) -> list[tuple[int, Row]]:
    """(training trajectories, row) of every Fig. 5 run: each count with each demonstration."""
    demos = _fig5_demos(cfg)  # the dataset read once, not once a count
    return [(n, _fig5_row(cfg, n, traj)) for n in cfg.fig5_trajectories for traj in demos]


def pending_rows(cfg: ReproduceConfig) -> list[tuple[str, int]]:
    """The (row slug, PPO seed)s that :func:`reproduce_imitation` would run now (``--plan``)."""
    if cfg.table == "fig5":  # one PPO seed a demonstration
        folder, seed = Path(cfg.out_dir) / "fig5", cfg.seeds[0]
        return [(r.slug, seed) for _, r in _fig5_rows(cfg) if not _done(cfg, r, seed, folder)]
    folder, rows = Path(cfg.out_dir) / f"table{cfg.table}", selected_rows(cfg)[0]
    return [(r.slug, s) for r in rows for s in cfg.seeds if not _done(cfg, r, s, folder)]


def reproduce_imitation(cfg: ReproduceConfig, on_row: Callable[[bool], None] | None = None) -> dict[str, Any]:
    """Every (row, seed) of Table III, the ladder or Fig. 5; ``on_row(skipped)`` after each one."""
    if cfg.table not in ("3", "ladder", "fig5"):
        raise TpilError(f"--table must be 1, 2, 3, ladder or fig5, got {cfg.table!r}")
    data = cfg.data_path
    if not Path(data).exists():
        raise TpilError(f"--data: {data} does not exist; collect it with `tpil collect ... --out {data}`")

    with open_dataset(data) as ds:
        env_id = ds.env_id
        if not ds.split_names("test"):
            raise TpilError(f"--data: {data} has no test split to take a demonstration from")
    env = next((name for name, eid in ENV_IDS.items() if eid == env_id), env_id)
    if cfg.table == "fig5":
        return _fig5(cfg, env, on_row)
    rows, all_rows = selected_rows(cfg)
    folder = Path(cfg.out_dir) / f"table{cfg.table}"
    mine = set(shard_of(pending_rows(cfg), cfg.shard))
    t0 = time.perf_counter()
    summary: dict[str, Any] = {}
    for row in rows:
        run = None
        for seed in cfg.seeds:
            skipped = _done(cfg, row, seed, folder)
            if not skipped and (row.slug, seed) not in mine:
                continue  # another shard's
            if row.rep and run is None and not skipped:
                run = representation(cfg, row.rep)  # trained only when a row still needs it
            res = _run_row(cfg, row, seed, folder, run)
            if res is not None:
                print(f"  {row.name} seed {seed}: success {res['success_rate']:.2f}", flush=True)
            if on_row:
                on_row(skipped)
            # the table holds every row's results found on disk (this call's and other calls'), so
            # reproductions of different rows running side by side keep one complete table
            found, kept = _collect(cfg, all_rows, folder)
            summary = _summary(cfg, env, all_rows, found, time.perf_counter() - t0, kept)
            ckpt.write_json(Path(cfg.out_dir) / f"table{cfg.table}.json", summary)
    return summary


def _summary(
    cfg: ReproduceConfig,
    env: str,
    rows: list[Row],
    results: dict[str, Any],
    wall: float,
    kept: dict[str, Any] | None = None,
) -> dict[str, Any]:
    table = summarise_rows(rows, results, kept)
    col = 0 if env == "blockworld" else 1
    for r in table:  # a wider-policy row sits beside the paper's row of the same name
        paper = PAPER_TABLE3.get(re.sub(r", \d+-\d+ policy$", "", r["row"]))
        r["paper"] = list(paper[col]) if paper and cfg.table == "3" else None
    return {
        "table": cfg.table,
        "env": env,
        "paper_column": "Minecraft" if env == "blockworld" else "Panda",
        "data": cfg.data_path,
        "ppo_steps": cfg.ppo_budget,
        "rep_steps": cfg.imitation_rep_steps,
        "seeds": sorted({int(k) for r in results.values() for k in r}),
        "overrides": dict(cfg.overrides()),
        "wall_seconds_this_call": wall,
        "rows": table,
    }


def _fig5(cfg: ReproduceConfig, env: str, on_row: Callable[[bool], None] | None = None) -> dict[str, Any]:
    """Ours (third-person) against the number of training trajectories: the dataset's first N training
    trajectories (a subset file per N, a representation each), the same test split, and PPO (the first of
    ``--seeds``) from each of its first ``--fig5-demos`` demonstrations. ``fig5.json`` holds every count
    whose runs exist in the folder, whichever call made them (one count per call resumes)."""
    folder = Path(cfg.out_dir) / "fig5"
    t0 = time.perf_counter()
    tag, seed = _fig5_tag(cfg), cfg.seeds[0]
    summary: dict[str, Any] = {}
    for n in cfg.fig5_trajectories:
        data = folder / "data" / f"train{n}.h5"
        if not data.exists():
            write_subset(cfg.data_path, data, n)
        run = representation(cfg, "ours", str(data), tag=f"-n{n}", out=folder)
        for row in (r for count, r in _fig5_rows(cfg) if count == n):  # kept as soon as each exists
            skipped = _done(cfg, row, seed, folder)
            res = _run_row(cfg, row, seed, folder, run)
            if on_row:
                on_row(skipped)
            if res is not None:
                print(f"  {n} training trajectories, {row.demo_traj}: success {res['success_rate']:.2f}",
                      flush=True)  # fmt: skip
        summary = {
            "table": "fig5",
            "env": env,
            "data": cfg.data_path,
            "reward": cfg.fig5_reward,
            "policy_width": cfg.policy_width,
            "ppo_steps": cfg.ppo_budget,
            "points": _fig5_points(folder, tag),
            "wall_seconds_this_call": time.perf_counter() - t0,
        }
        ckpt.write_json(Path(cfg.out_dir) / "fig5.json", summary)  # fmt: skip
    return summary


def _fig5_points(folder: Path, tag: str) -> list[dict[str, Any]]:
    """One point per training-trajectory count with a finished run in ``folder``: success and continuous
    reward per run (one a demonstration)."""
    found: dict[int, dict[tuple[str, int], dict[str, Any]]] = {}
    for slug, seed, result in _seed_runs(folder, f"ours-tpv-n*{tag}-traj_*", "imitate.json"):
        m = re.fullmatch(rf"ours-tpv-n(\d+){re.escape(tag)}-(traj_\w+)", slug)
        if m:
            found.setdefault(int(m.group(1)), {})[(m.group(2), seed)] = result
    points = []
    for count, per in sorted(found.items()):
        keys = sorted(per)
        succ = [per[k]["success_rate"] for k in keys]
        reward = float(np.mean([per[k]["continuous_reward_mean"] for k in keys]))
        points.append({"train_trajectories": count, "demos": [t for t, _ in keys],
                       "seeds": sorted({s for _, s in keys}), "success_mean": float(np.mean(succ)),
                       "success_per_run": succ,
                       "continuous_reward_mean": reward})  # fmt: skip
    return points
