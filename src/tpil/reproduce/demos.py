"""``tpil reproduce --table demos``: imitation from many demonstrations, one PPO seed each.

What a user does is pick one demonstration of their own and imitate it, so this table varies what they vary:
the demonstration, and the dataset and representation it comes with. Its demonstrations are the first
``--demos`` test trajectories of each dataset (``--data`` and every ``--demo-data``), each dataset with its
own representations (trained once, seed 0). Every (row, dataset, demonstration) runs ``tpil imitate`` with
the default recipe and writes its own ``imitate.json`` as soon as it finishes; the table is rebuilt from
every finished run in the folder, whichever call made it, so calls for different datasets or rows can run
side by side and an interrupted table resumes where it stopped.

Per row: success per demonstration, mean and median, how many reach 0.5, the final policy's and the
learned-return selection's success beside the oracle-selected one, ours against TCN on the same
demonstrations, and how well the reward check before PPO predicted success (Spearman over demonstrations).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from tpil import checkpoint as ckpt
from tpil.data.dataset import open_dataset
from tpil.errors import TpilError
from tpil.reproduce.command import ReproduceConfig
from tpil.reproduce.fingerprints import DATA_FINGERPRINT, FINGERPRINT, check_fingerprint, fingerprint
from tpil.reproduce.ledger import Ledger, Records, bare, shard_of
from tpil.reproduce.rows import (
    DEMO_ROWS,
    PAIRS,
    RECIPE,
    REPRESENTATIONS,
    Row,
    default_obs,
)
from tpil.rl.config import ImitateConfig
from tpil.rl.imitate import imitate
from tpil.rl.registry import ORDERED_RULES, OT_PACE
from tpil.rl.stops import selected_step
from tpil.train import TrainConfig, train

CHECK_STATS = ("auc_success", "gap_expert_30", "expert_path_spearman")


def demos_dir(cfg: ReproduceConfig) -> Path:
    """Where the table's runs go (its JSON is ``OUT/demos.json``; ``--imitate-set``: ``OUT/demos-TAG``,
    ``OUT/demos-TAG.json``)."""
    return Path(cfg.out_dir) / f"demos{cfg.recipe_tag}"


def reps_dir(cfg: ReproduceConfig) -> Path:
    """The table's representations, shared by every recipe."""
    return Path(cfg.out_dir) / "demos" / "reps"


def summary_path(cfg: ReproduceConfig) -> Path:
    return Path(cfg.out_dir) / f"demos{cfg.recipe_tag}.json"


def selected(cfg: ReproduceConfig) -> list[Row]:
    """The rows this call runs (``--rows``; all when empty)."""
    return [r for r in DEMO_ROWS if not cfg.rows or r.slug in cfg.rows]


def planned(cfg: ReproduceConfig) -> int:
    """(row, demonstration)s of the table (``--plan``)."""
    return len(selected(cfg)) * cfg.demos * len(cfg.datasets)


def _demonstrations(cfg: ReproduceConfig) -> list[tuple[str, str]]:
    """(dataset, test trajectory) of every demonstration, the datasets in order."""
    out = []
    for data in cfg.datasets:
        if not Path(data).is_file():
            collect_from_fingerprint(cfg, data)
        with open_dataset(data) as ds:
            test = ds.split_names("test")
        if len(test) < cfg.demos:
            raise TpilError(f"--demos {cfg.demos}: {data} has {len(test)} test trajectories; collect more or "
                            "lower --demos")  # fmt: skip
        out += [(data, t) for t in test[: cfg.demos]]
    return out


def run_dir(cfg: ReproduceConfig, row: Row, data: str, traj: str) -> Path:
    return demos_dir(cfg) / f"{row.slug}-{Path(data).stem}-{traj}-s{cfg.demos_seed}"


def collect_from_fingerprint(cfg: ReproduceConfig, data: str) -> None:
    """A missing dataset of the table, collected as the kept representations of it were made from (their
    fingerprint holds how it was collected): on a new machine the table starts from the repository."""
    from tpil.data.collect import CollectConfig, collect

    made = sorted(reps_dir(cfg).glob(f"*-{Path(data).stem}-*/{FINGERPRINT}"))
    if not made:
        raise TpilError(f"--data: {data} does not exist; collect it with `tpil collect ... --out {data}`")
    how = json.loads(made[0].read_text())["data"]
    fields = {k: how[k] for k in DATA_FINGERPRINT if how.get(k) is not None}
    fields["rig_param"] = tuple(fields.get("rig_param", ()))
    print(f"  collecting {data} as {made[0].parent.name} was made from ({how['trajectories']} trajectories, "
          f"seed {how['seed']})", flush=True)  # fmt: skip
    collect(CollectConfig(out=data, **fields), progress=False)


def representation(cfg: ReproduceConfig, name: str, data: str) -> str:
    """The run of representation ``name`` on ``data``: the one kept in the results folder when its
    fingerprint matches (:func:`check_fingerprint`), else trained here (fp32 NCHW, the setting imitation
    was measured with on every CPU)."""
    model, v_dim = REPRESENTATIONS[name]
    steps = cfg.imitation_rep_steps
    path = reps_dir(cfg) / f"{name}-{Path(data).stem}-{steps}"
    compute = {"precision": "fp32", "channels_last": "off"}
    tc = TrainConfig(data=data, out=str(path), model=model, v_dim=v_dim, steps=steps, seed=0,
                     eval_every=steps, **{**compute, **dict(cfg.overrides())})  # fmt: skip
    want = fingerprint(data, tc)
    if (path / "model.safetensors").exists() and (path / "train_summary.json").exists():
        check_fingerprint(path, want)
        return str(path)
    print(f"  training representation {name} on {data} ({steps} steps) -> {path}", flush=True)
    train(tc, overwrite=True, progress=False)
    ckpt.write_json(path / FINGERPRINT, want)
    return str(path)


def demo_record(result: dict[str, Any], data: str, traj: str) -> dict[str, Any]:
    """What the table keeps of one run: success of each selection, the reward check's figures."""
    sel = result.get("selections", {})
    return {
        "data": data,
        "traj": traj,
        "success_rate": float(result["success_rate"]),
        "continuous_reward_mean": float(result["continuous_reward_mean"]),
        "selected_step": selected_step(result),
        "selections": {k: float(v["success_rate"]) for k, v in sel.items()},
        "reward_check": result.get("reward_check"),
        "reward_exploit": result.get("reward_exploit"),
        "train_seconds": float(result.get("train_seconds", 0.0)),
        "ppo_steps": int(result.get("steps", 0)),
    }


def _key(row: Row, data: str, traj: str) -> str:
    """A demonstration run's name in the table: ROW-DATASET-TRAJ (its folder adds the seed)."""
    return f"{row.slug}-{Path(data).stem}-{traj}"


def _fingerprint(cfg: ReproduceConfig) -> dict[str, Any]:
    """What a run of the table is made with: the budgets, the seed and the reward (the default recipe's
    reward changes between versions: a run of another reward is not this table's)."""
    set_ = dict(cfg.imitate_overrides())
    ic = ImitateConfig(
        run="-", **{"reward": RECIPE["reward"], **{k: v for k, v in set_.items() if k in RULES}}
    )
    obs = set_.get("obs") or default_obs(cfg.env)
    return {"ppo_steps": cfg.ppo_budget, "rep_steps": cfg.imitation_rep_steps, "seed": cfg.demos_seed,
            "reward": ic.reward, **rules_of(vars(ic)), **obs_of(obs)}  # fmt: skip


RULES = ("reward", "preset", "advance", "off_gate", "tau", "pace")  # what decides a run's reward, its rules


def obs_of(obs: str | None) -> dict[str, Any]:
    """What a run's observation adds to its fingerprint: nothing for the paper's ``h`` (every run made before
    the observation had a per-env default saw it), else the observation (the block world's h+proprio)."""
    return {} if obs in (None, "h") else {"obs": obs}


def rules_of(config: dict[str, Any]) -> dict[str, Any]:
    """The reward's rules a run was made with, from its config (``imitate.json``'s): the ordered reward's
    ``advance`` and ``off_gate`` (a run made before they existed had the first rules: nearest, penalty),
    orca's ``tau``, ot's and temporal-ot's ``pace`` (before it existed: stretch); nothing for the others."""
    if config.get("reward") == "ordered":
        return {name: config.get(name) or first for name, first in ORDERED_RULES.items()}
    if config.get("reward") == "orca":
        return {"tau": config.get("tau")}
    if config.get("reward") in ("ot", "temporal-ot"):
        return {"pace": config.get("pace") or OT_PACE}
    return {}


def _from_folder(cfg: ReproduceConfig, folder: Path) -> dict[str, Any] | None:
    """The record of a finished run folder, with the fingerprint of what made it (None: unfinished)."""
    f = folder / "imitate.json"
    if not f.exists():
        return None
    res = json.loads(f.read_text())
    rep = Path(str(res["config"]["run"])).name  # REP-DATASET-STEPS, as representation() names it
    row = next((r for r in DEMO_ROWS if folder.name.startswith(f"{r.slug}-") and rep.startswith(f"{r.rep}-")),
               None)  # fmt: skip
    if row is None:
        return None
    steps = int(rep.rsplit("-", 1)[1]) if rep.rsplit("-", 1)[-1].isdigit() else -1
    ds = rep.removeprefix(f"{row.rep}-").rsplit("-", 1)[0]
    fp = {"ppo_steps": int(res.get("steps", -1)), "rep_steps": steps, "seed": int(res["config"]["seed"]),
          "reward": res["config"].get("reward"), **rules_of(res["config"]),
          **obs_of(res["config"].get("obs"))}  # fmt: skip
    return {**demo_record(res, ds, res["demo_traj"]), "slug": row.slug, "fingerprint": fp}


def book(cfg: ReproduceConfig) -> Ledger:
    """The table's records: run folders, the ledger, then ``demos.json`` (made with these budgets)."""

    def legacy() -> Records:
        try:
            old = json.loads((summary_path(cfg)).read_text())
            fp = {
                "ppo_steps": old["ppo_steps"],
                "rep_steps": old["rep_steps"],
                "seed": old["seed"],
                "reward": old.get("recipe", {}).get("reward", "progress"),
                **rules_of({"reward": "progress", **old.get("recipe", {})}),
                **obs_of(old.get("recipe", {}).get("obs")),
            }  # before 0.2: the progress reward; a recipe without rules: the ordered reward's first
            return {f"{r['slug']}-{rec['data']}-{rec['traj']}": {int(old["seed"]): {
                        **rec, "slug": r["slug"], "row": f"{r['slug']}-{rec['data']}-{rec['traj']}",
                        "seed": int(old["seed"]), "fingerprint": fp}}
                    for r in old["rows"] for rec in r["demos"]}  # fmt: skip
        except (OSError, ValueError, KeyError, TypeError):
            return {}

    runs = demos_dir(cfg)
    return Ledger(cfg.out_dir, f"demos{cfg.recipe_tag}", legacy=legacy,
                  from_run=lambda key, seed: _from_folder(cfg, runs / f"{key}-s{seed}"))  # fmt: skip


def pending(cfg: ReproduceConfig) -> list[tuple[str, int]]:
    """(row slug, PPO seed) per demonstration still to run (``--plan``; all shards)."""
    ledger, fp = book(cfg), _fingerprint(cfg)
    return [(r.slug, cfg.demos_seed) for r, data, traj in _runs(cfg)
            if cfg.force or ledger.get(_key(r, data, traj), cfg.demos_seed, fp) is None]  # fmt: skip


def _runs(cfg: ReproduceConfig) -> list[tuple[Row, str, str]]:
    return [(row, data, traj) for row in selected(cfg) for data, traj in _demonstrations(cfg)]


def reproduce_demos(cfg: ReproduceConfig) -> dict[str, Any]:
    """This shard's (row, demonstration)s still to run; rewrites ``out/demos.json`` after each one."""
    ledger, fp = book(cfg), _fingerprint(cfg)
    todo = [r for r in _runs(cfg) if cfg.force or ledger.get(_key(*r), cfg.demos_seed, fp) is None]
    t0 = time.perf_counter()
    for row, data, traj in shard_of(todo, cfg.shard):
        key = _key(row, data, traj)
        if not ledger.acquire(key, cfg.demos_seed):
            print(f"  {row.name}, {Path(data).stem} {traj}: claimed by another process, skipped", flush=True)
            continue
        try:
            assert row.rep is not None
            run = representation(cfg, row.rep, data)
            recipe = {"reward": row.reward, "policy_width": row.policy_width, **dict(cfg.imitate_overrides())}
            ic = ImitateConfig(
                run=run, demo=row.demo, demo_traj=traj, steps=cfg.ppo_budget, seed=cfg.demos_seed,
                out=str(run_dir(cfg, row, data, traj)), n_envs=cfg.n_envs, vec=cfg.vec,
                eval_every=cfg.eval_every, eval_episodes=cfg.eval_episodes, final_episodes=cfg.final_episodes,
                check_episodes=cfg.check_episodes,
                **recipe,
            )  # fmt: skip
            res = imitate(ic, overwrite=True, progress=False)
            rec = {**demo_record(res, Path(data).stem, traj), "slug": row.slug}
            ledger.put(key, cfg.demos_seed, fp, rec)
        finally:
            ledger.release(key, cfg.demos_seed)
        print(f"  {row.name}, {Path(data).stem} {traj}: success {res['success_rate']:.2f}", flush=True)
        ckpt.write_json(summary_path(cfg), summarise(cfg, time.perf_counter() - t0))
    summary = summarise(cfg, time.perf_counter() - t0)
    ckpt.write_json(summary_path(cfg), summary)
    return summary


def _found(cfg: ReproduceConfig) -> dict[str, list[dict[str, Any]]]:
    """Every record at this table's budgets, by row: the finished run folders (any dataset, any call),
    then the ledger's and ``demos.json``'s (run folders deleted, or run on another machine)."""
    fp = _fingerprint(cfg)
    found: dict[str, dict[tuple[str, str], dict[str, Any]]] = {}
    folders = [_from_folder(cfg, d) for d in sorted(demos_dir(cfg).glob(f"*-s{cfg.demos_seed}"))]
    mine = [bare(r) for r in folders if r is not None and r["fingerprint"] == fp]
    recorded = [rec for seeds in book(cfg).bare_records(lambda r, s: fp).values() for rec in seeds.values()]
    for rec in mine + recorded:
        found.setdefault(rec["slug"], {}).setdefault((rec["data"], rec["traj"]), rec)
    return {slug: [recs[k] for k in sorted(recs)] for slug, recs in found.items()}


def _spearman(a: list[float], b: list[float]) -> float | None:
    from scipy.stats import spearmanr

    if len(a) < 3 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return None
    return float(spearmanr(a, b).statistic)


def row_summary(
    row: Row, recs: list[dict[str, Any]], others: dict[str, list[dict[str, Any]]]
) -> dict[str, Any]:
    """One row of the table from its per-demonstration records."""
    succ = [r["success_rate"] for r in recs]
    entry: dict[str, Any] = {
        "row": row.name, "slug": row.slug, "demos": recs, "n": len(recs),
        "success_mean": float(np.mean(succ)), "success_median": float(np.median(succ)),
        "at_least_half": int(sum(s >= 0.5 for s in succ)),
    }  # fmt: skip
    for sel in ("last", "learned-return"):
        vals = [r["selections"].get(sel) for r in recs]
        entry[f"{sel}_mean"] = float(np.mean(vals)) if vals and None not in vals else None
    checked = [r for r in recs if r.get("reward_check")]
    entry["check_spearman"] = {
        k: _spearman([r["reward_check"][k] for r in checked], [r["success_rate"] for r in checked])
        for k in CHECK_STATS
    }
    entry["check_ordered"] = int(sum(bool(r["reward_check"]["ordered"]) for r in checked))
    pair = PAIRS.get(row.slug)
    if pair and pair in others:
        theirs = {(r["data"], r["traj"]): r["success_rate"] for r in others[pair]}
        paired = [
            (r["success_rate"], theirs[(r["data"], r["traj"])])
            for r in recs
            if (r["data"], r["traj"]) in theirs
        ]
        entry["paired"] = {"against": pair, "n": len(paired), "wins": int(sum(a > b for a, b in paired)),
                           "ties": int(sum(a == b for a, b in paired))}  # fmt: skip
    return entry


def summarise(cfg: ReproduceConfig, wall: float) -> dict[str, Any]:
    found = _found(cfg)
    rows = [row_summary(r, found[r.slug], found) for r in DEMO_ROWS if found.get(r.slug)]
    fp = _fingerprint(cfg)
    rules: dict[str, Any] = {k: fp[k] for k in ("advance", "off_gate", "tau", "pace") if k in fp}
    recipe: dict[str, Any] = {**RECIPE, **dict(cfg.imitate_overrides()), **rules}
    return {"table": "demos", "datasets": [str(d) for d in cfg.datasets], "demos_per_dataset": cfg.demos,
            "ppo_steps": cfg.ppo_budget, "rep_steps": cfg.imitation_rep_steps, "seed": cfg.demos_seed,
            "recipe": recipe, "wall_seconds_this_call": wall, "rows": rows}  # fmt: skip
