"""``tpil``: one sub-command per pipeline step. Bad input: one line on stderr, exit code 2."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

from tpil.errors import TpilError


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad flag in one line (no usage block) and exits with 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


# --- info --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class InfoConfig:
    """:param file: dataset to summarise. :param json: print the summary as JSON."""

    file: str
    json: bool = False


def format_summary(s: dict[str, object]) -> str:
    views = s["views"]
    assert isinstance(views, dict)
    split = s["split"]
    assert isinstance(split, dict)
    lengths = s["trajectory_length"]
    assert isinstance(lengths, dict)
    rows = [
        ("file", s["path"]),
        ("env", s["env_id"]),
        ("trajectories", s["trajectories"]),
        ("views", f"1 FPV + {views['tpv']} TPV"),
        ("frames per view", s["frames_per_view"]),
        ("frames, all views", s["frames_total"]),
        ("trajectory length", f"{lengths['min']}..{lengths['max']}"),
        ("split", f"{split['train']} train / {split['test']} test"),
        ("expert success", f"{float(s['success_rate']):.1%}"),  # type: ignore[arg-type]
        ("image size", f"{s['image_size']}x{s['image_size']}"),
        ("fps", s["fps"]),
        ("created by", s["created_by"]),
    ]
    w = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{w}}  {v}" for k, v in rows)


def run_info(cfg: InfoConfig) -> None:
    from tpil.data.dataset import open_dataset

    with open_dataset(cfg.file) as ds:
        s = ds.summary()
    print(json.dumps(s, indent=2) if cfg.json else format_summary(s))


# --- collect -----------------------------------------------------------------------------------------
def run_collect(args: argparse.Namespace) -> None:
    from tpil.data.collect import CollectConfig, collect

    cfg = CollectConfig(
        env=args.env,
        trajectories=args.trajectories,
        views=args.views,
        size=args.size,
        out=args.out,
        seed=args.seed,
        test_fraction=args.test_fraction,
        workers=args.workers,
        overwrite=args.overwrite,
        after_success=args.after_success,
    )
    summary = collect(cfg, progress=not args.quiet)
    print(format_summary(summary))


# --- export-video ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ExportVideoConfig:
    """:param file: dataset. :param traj: trajectory name (``tpil info`` lists the count; names are
    ``traj_0000``...). :param out: .mp4 or .gif (default: next to the dataset). :param scale: pixel
    upscaling. :param fps: playback rate (default: the dataset's). :param frame: with a .png ``out``,
    the timestep to draw (default: the middle one)."""

    file: str
    traj: str
    out: str | None = None
    scale: int = 2
    fps: float | None = None
    frame: int | None = None


def run_export_video(cfg: ExportVideoConfig) -> None:
    from tpil.data.dataset import open_dataset
    from tpil.viz.video import trajectory_grid_frames, write_video

    if cfg.scale < 1:
        raise TpilError(f"--scale must be at least 1, got {cfg.scale}")
    with open_dataset(cfg.file) as ds:
        traj = ds[cfg.traj]
        frames = trajectory_grid_frames(traj, cfg.scale)
        fps = cfg.fps or float(ds.attrs.get("fps", 10.0)) or 10.0
    if cfg.out and cfg.out.lower().endswith(".png"):
        t = frames.shape[0] // 2 if cfg.frame is None else cfg.frame
        if not 0 <= t < frames.shape[0]:
            raise TpilError(f"--frame must be in [0, {frames.shape[0] - 1}] for {cfg.traj}, got {t}")
        frames = frames[t : t + 1]
    out = cfg.out or str(Path(cfg.file).with_name(f"{Path(cfg.file).stem}-{cfg.traj}.mp4"))
    path = write_video(frames, out, fps)
    print(f"wrote {path} ({frames.shape[0]} frames, {frames.shape[2]}x{frames.shape[1]}, FPV + TPV grid)")


# --- train / evaluate --------------------------------------------------------------------------------
def _train_config(a: argparse.Namespace) -> object:
    from tpil.train import TrainConfig

    kw = {f: getattr(a, f) for f in TrainConfig.__dataclass_fields__ if getattr(a, f, None) is not None}
    if a.tc_only:
        kw |= {"recon": False, "permute": "none"}
    if a.no_recon:
        kw["recon"] = False
    return TrainConfig(**kw)


def run_train(a: argparse.Namespace) -> None:
    from tpil.train import TrainConfig, train

    cfg = _train_config(a)
    assert isinstance(cfg, TrainConfig)
    result = train(cfg, resume=a.resume, overwrite=a.overwrite, progress=not a.quiet)
    from tpil.evaluate import format_table

    print(format_table([(cfg.out, result)]))
    print(f"run saved in {cfg.out} ({result['train_seconds']:.0f} s)")


def run_evaluate(a: argparse.Namespace) -> None:
    from tpil.evaluate import evaluate_run, format_table

    rows = []
    for run in a.runs:
        rows.append((run, evaluate_run(run, a.data, a.metric, a.frames, a.split)))
    print(format_table(rows))
    print(
        f"{a.split} split: alignment = mean |i - nn(i)| / L over trajectories and TPV views (lower is better)"
    )


# --- imitate -----------------------------------------------------------------------------------------
def run_imitate(a: argparse.Namespace) -> None:
    from tpil.cliconfig import config_from_args
    from tpil.rl.config import ImitateConfig
    from tpil.rl.imitate import format_result, imitate

    cfg = config_from_args(ImitateConfig, a)
    result = imitate(cfg, overwrite=a.overwrite, progress=not a.quiet)
    xi = f" (xi_r {result['xi_r']:.3f})" if result["xi_r"] is not None else ""
    label = f"{cfg.demo} demo, {cfg.reward} reward{xi}"
    print(format_result(label, result))
    print(f"best model at step {result['best_step']}; {result['env_steps_per_s']:.0f} env steps/s")


# --- reward-check ------------------------------------------------------------------------------------
def run_reward_check(a: argparse.Namespace) -> None:
    from pathlib import Path

    from tpil import checkpoint as ckpt
    from tpil.cliconfig import config_from_args
    from tpil.outputs import check_output_dir, prepare_output_dir
    from tpil.rl.config import RewardCheckConfig
    from tpil.rl.reward_check import format_reward_check, reward_check
    from tpil.viz.reward import plot_reward_traces

    cfg = config_from_args(RewardCheckConfig, a)
    ckpt.read_config(cfg.run)
    out_arg = cfg.out or str(Path(cfg.run) / f"reward-check-{cfg.demo}")
    inputs = [cfg.run] + ([cfg.data] if cfg.data else [])
    check_output_dir(out_arg, "reward-check", inputs, a.overwrite)
    summary = reward_check(cfg)
    out = prepare_output_dir(out_arg, "reward-check", inputs, a.overwrite)
    ckpt.write_json(out / "reward_check.json", summary)
    plot_reward_traces(summary, out / "reward_trace.png")
    print(format_reward_check(summary))
    print(f"wrote {out}/reward_check.json and reward_trace.png")


# --- reproduce ---------------------------------------------------------------------------------------
def run_reproduce(a: argparse.Namespace) -> None:
    from tpil.reproduce import ReproduceConfig, format_markdown, reproduce, with_steps
    from tpil.train import TrainConfig

    if a.env not in ("panda", "blockworld"):
        raise TpilError(f"--env must be panda or blockworld, got {a.env!r}")
    if a.data is None:
        a.data = f"data/{a.env}.h5"
    if a.out is None:
        a.out = "results" if a.env == "panda" else f"results/{a.env}"
    overrides = []
    for item in a.set or []:
        key, _, val = item.partition("=")
        if not key or not _:
            raise TpilError(f"--set: expected KEY=VALUE (a tpil train field), got {item!r}")
        if key not in TrainConfig.__dataclass_fields__:
            raise TpilError(f"--set: {key!r} is not a tpil train field; see `tpil train --help`")
        try:
            overrides.append((key, json.loads(val)))
        except json.JSONDecodeError:
            overrides.append((key, val))
    try:
        seeds = tuple(int(s) for s in a.seeds.split(","))
    except ValueError:
        raise TpilError(
            f"--seeds: expected comma-separated integers such as 0,1,2, got {a.seeds!r}"
        ) from None
    if a.table in ("3", "ladder", "fig5"):
        from tpil.reproduce_imitation import ImitationTableConfig, format_imitation_table, reproduce_imitation

        cfg3 = ImitationTableConfig(
            table=a.table,
            data=a.data,
            out=a.out,
            rep_steps=a.steps or 1000,
            ppo_steps=a.ppo_steps or (50_000 if a.env == "blockworld" else 100_000),
            seeds=seeds,
            best_reward=a.best_reward,
            policy_width=a.policy_width,
            force=a.force,
            rows=tuple(r for r in (a.rows or "").split(",") if r),
            overrides=tuple(overrides),
        )
        s3 = reproduce_imitation(cfg3)
        print(format_imitation_table(s3))
        if a.table == "fig5":
            from tpil.viz.reward import plot_fig5

            print(f"wrote {plot_fig5(s3, Path(a.out) / 'fig5.png')}")
        print(f"{a.out}/{'fig5' if a.table == 'fig5' else 'table' + a.table}.json written")
        return
    cfg = ReproduceConfig(
        table=a.table,
        data=a.data,
        out=a.out,
        seeds=seeds,
        jobs=a.jobs,
        overrides=tuple(overrides),
        env=a.env,
    )
    cfg = with_steps(cfg, a.budget, a.steps)
    summary = reproduce(cfg)
    print(format_markdown(summary))
    print(f"{cfg.out}/table{cfg.table}.json written ({summary['wall_seconds']:.0f} s)")


# --- demo --------------------------------------------------------------------------------------------
def run_demo(args: argparse.Namespace) -> None:
    """The whole pipeline on a small default, in a few minutes on 2 cores: collect Panda trajectories,
    train the dual AE (8-d v), evaluate its alignment against multi-view TCN, imitate one third-person
    demonstration with PPO, and compare with a random policy on the same episodes."""
    from tpil.data.collect import CollectConfig, collect
    from tpil.evaluate import format_table
    from tpil.rl.config import ImitateConfig
    from tpil.rl.imitate import episode_length, evaluate_random, format_result, imitate
    from tpil.train import TrainConfig, train

    data, runs = args.out, Path(args.runs)
    print(f"[demo 1/5] collecting 10 Panda trajectories (1 FPV + 9 TPV, 64x64) into {data}")
    summary = collect(CollectConfig(env="panda", trajectories=10, views=9, size=64, out=data, overwrite=True))
    print(format_summary(summary))
    rows = []
    for name, model, v_dim in (("dual-ae-v8", "dual-ae", 8), ("tcn-multi", "tcn-multi", 0)):
        print(f"[demo 2/5] training {name} for {args.steps} steps")
        cfg = TrainConfig(
            data=data, out=str(runs / name), model=model, v_dim=v_dim, steps=args.steps, eval_every=args.steps
        )
        rows.append((name, train(cfg, overwrite=True)))
    print("[demo 3/5] test-split alignment error (lower is better)")
    print(format_table(rows))
    print(
        f"[demo 4/5] PPO from one third-person demonstration ({args.reward} reward), {args.ppo_steps} steps"
    )
    icfg = ImitateConfig(
        run=str(runs / "dual-ae-v8"),
        demo="tpv",
        reward=args.reward,
        policy_width=args.policy_width,
        steps=args.ppo_steps,
        eval_every=max(args.ppo_steps // 2, 1),
        eval_episodes=min(20, args.episodes),
        final_episodes=args.episodes,
    )
    result = imitate(icfg, overwrite=True)
    print("[demo 5/5] the random policy on the same env and episodes")
    env_id = "tpil/PandaPick-v0"
    rand = evaluate_random(env_id, 64, episode_length(env_id), icfg.final_episodes, icfg.seed + 20_000, icfg)
    print(format_result("random policy", rand))
    width = f", {args.policy_width}-{args.policy_width} policy" if args.policy_width else ""
    print(format_result(f"ours (third-person, {args.reward}{width})", result))
    print(f"done: dataset {data}, runs in {runs}/ (TensorBoard: tensorboard --logdir {runs})")


# --- entry point -------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="tpil", description="Third-person imitation learning with egomotion.")
    from tpil import __version__

    ap.add_argument("--version", action="version", version=f"tpil {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    c = sub.add_parser("collect", help="record expert trajectories (FPV + TPV) into an HDF5 dataset")
    c.add_argument("env", help="environment: panda (or a tpil/... Gymnasium id)")
    c.add_argument("--trajectories", type=int, default=30, help="number of trajectories (default 30)")
    c.add_argument("--views", type=int, default=9, help="third-person views to record (default 9)")
    c.add_argument("--size", type=int, default=64, help="image side in pixels, >= 16 (default 64)")
    c.add_argument("--out", required=True, help="output .h5 file")
    c.add_argument("--seed", type=int, default=0, help="trajectory i uses seed + i (default 0)")
    c.add_argument("--test-fraction", type=float, default=0.2, help="trajectories kept for test (0.2)")
    c.add_argument("--workers", type=int, default=0, help="worker processes (default: all cores)")
    c.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    c.add_argument(
        "--after-success",
        type=int,
        default=None,
        metavar="N",
        help="end each trajectory N frames after the expert's first success; -1 keeps the full episode "
        "(default: the env's choice: blockworld 0, panda -1)",
    )
    c.add_argument("--quiet", action="store_true", help="no progress bar")

    i = sub.add_parser("info", help="summarise a dataset")
    i.add_argument("file")
    i.add_argument("--json", action="store_true", help="print JSON")

    v = sub.add_parser("export-video", help="write an mp4/GIF grid of all views of one trajectory")
    v.add_argument("file")
    v.add_argument("--traj", required=True, help="trajectory name, e.g. traj_0000")
    v.add_argument("--out", default=None, help=".mp4 or .gif (default: next to the dataset)")
    v.add_argument("--scale", type=int, default=2, help="pixel upscaling (default 2)")
    v.add_argument("--fps", type=float, default=None, help="playback rate (default: the dataset's)")
    v.add_argument("--frame", type=int, default=None, help="timestep drawn when --out is a .png")

    t = sub.add_parser("train", help="train a representation (dual AE or TCN) on a dataset's train split")
    t.add_argument("--data", required=True, help="dataset .h5 with train and test splits")
    t.add_argument("--out", required=True, help="run directory")
    t.add_argument("--model", default="dual-ae", help="dual-ae | tcn-multi | tcn-single (default dual-ae)")
    t.add_argument("--v-dim", dest="v_dim", type=int, help="viewpoint code size: 0, 4, 8 (default), 12")
    t.add_argument("--steps", type=int, help="optimizer steps (default 2000)")
    t.add_argument("--lr", type=float, help="Adam learning rate (default 3e-4)")
    t.add_argument("--width", type=int, help="first-layer channels (default 16)")
    t.add_argument("--groups", type=int, help="contrastive groups per step (default 4)")
    t.add_argument("--k", type=int, help="timesteps per group (default 16)")
    t.add_argument("--xi", type=int, help="min distance of a negative, in steps (default 5)")
    t.add_argument("--tau", type=float, help="cosine scale of the critic (default 10)")
    t.add_argument("--margin", type=float, help="TCN triplet margin (default 0.2)")
    t.add_argument("--alpha", type=float, help="weight of L_tc (default 1)")
    t.add_argument("--beta", type=float, help="weight of L_permute (default 1)")
    t.add_argument("--permute", help="permute (default) | vmatch | none  (Table II)")
    t.add_argument("--pixel-scale", dest="pixel_scale", help="image (paper's sums) | pixel (means)")
    t.add_argument("--shift", type=int, help="camera-jitter augmentation, max pixels (default 0: off)")
    t.add_argument("--no-recon", action="store_true", help="drop L_recon (Table II)")
    t.add_argument("--tc-only", action="store_true", help="L_tc alone (Table II)")
    t.add_argument("--seed", type=int, help="seed (default 0)")
    t.add_argument("--eval-every", dest="eval_every", type=int, help="steps between test evaluations")
    t.add_argument("--ckpt-every", dest="ckpt_every", type=int, help="steps between checkpoints")
    t.add_argument("--precision", help="fp32 (default) | bf16")
    t.add_argument("--channels-last", dest="channels_last", action="store_const", const=True)
    t.add_argument("--threads", type=int, help="torch threads (default: all cores)")
    t.add_argument("--resume", action="store_true", help="continue the run in --out up to --steps")
    t.add_argument("--overwrite", action="store_true", help="replace a non-empty --out")
    t.add_argument("--quiet", action="store_true", help="no progress bar")

    e = sub.add_parser("evaluate", help="alignment error of trained runs on the test split")
    e.add_argument("runs", nargs="+", help="run directories")
    e.add_argument("--data", default=None, help="dataset (default: the one the run was trained on)")
    e.add_argument("--metric", default="euclidean", choices=["euclidean", "cosine"])
    e.add_argument("--frames", type=int, default=None, help="only the first N steps of each trajectory")
    e.add_argument("--split", default="test", help="test (default) | train (to tell overfitting)")

    from tpil.cliconfig import add_config_args

    m = sub.add_parser("imitate", help="PPO from one demonstration with the embedding reward")
    from tpil.rl.config import ImitateConfig

    add_config_args(m, ImitateConfig, positional=("run",))
    m.add_argument("--overwrite", action="store_true", help="replace a non-empty --out written by tpil")
    m.add_argument("--quiet", action="store_true", help="no progress bar")

    from tpil.rl.config import RewardCheckConfig

    rc = sub.add_parser(
        "reward-check", help="score expert, noisy and random rollouts with the learned reward"
    )
    add_config_args(rc, RewardCheckConfig, positional=("run",))
    rc.add_argument("--overwrite", action="store_true", help="replace a non-empty --out written by tpil")

    r = sub.add_parser("reproduce", help="train and evaluate every row of a paper table")
    r.add_argument("--env", default="panda", help="panda (default) | blockworld")
    r.add_argument(
        "--table",
        required=True,
        help="1 (alignment vs v_dim and TCN), 2 (loss ablations), 3 (imitation), ladder (PPO on the true "
        "reward), fig5 (success vs training trajectories)",
    )
    r.add_argument("--data", default=None, help="dataset (default data/ENV.h5)")
    r.add_argument("--out", default=None, help="runs and JSON (default results/, results/blockworld/)")
    r.add_argument("--budget", default=None, help="quick (300 steps) | paper (1500 steps, default)")
    r.add_argument("--steps", type=int, default=None, help="steps per row (overrides --budget)")
    r.add_argument("--seeds", default="0,1,2", help="comma-separated seeds (default 0,1,2)")
    r.add_argument("--jobs", type=int, default=2, help="rows trained at once (default 2)")
    r.add_argument(
        "--ppo-steps",
        dest="ppo_steps",
        type=int,
        default=None,
        help="Table 3 PPO steps (default: the paper's, 100000 on panda, 50000 on blockworld)",
    )
    r.add_argument("--set", action="append", help="KEY=VALUE applied to every row (a tpil train field)")
    r.add_argument("--best-reward", default="progress", help="Table 3's non-paper reward rows (progress)")
    r.add_argument("--policy-width", type=int, default=0, help="Table 3/fig5 policy width (0: the paper's)")
    r.add_argument("--rows", default=None, help="Table 3/ladder: only these row slugs (comma-separated)")
    r.add_argument("--force", action="store_true", help="Table 3/ladder/fig5: rerun rows whose result exists")

    d = sub.add_parser("demo", help="run the pipeline end to end on a small built-in default")
    d.add_argument("--out", default="data/demo-panda.h5", help="where the demo dataset goes")
    d.add_argument("--runs", default="runs/demo", help="where the demo's runs go")
    d.add_argument("--steps", type=int, default=300, help="representation training steps (300)")
    d.add_argument("--ppo-steps", dest="ppo_steps", type=int, default=50000, help="PPO steps (50000)")
    d.add_argument("--reward", default="progress", help="imitation reward (progress; see tpil imitate)")
    d.add_argument("--policy-width", type=int, default=64, help="policy width (64; 0: the paper's 16-16)")
    d.add_argument("--episodes", type=int, default=40, help="final evaluation episodes, each policy (40)")
    return ap


COMMANDS: dict[str, Callable[[argparse.Namespace], None]] = {
    "collect": run_collect,
    "info": lambda a: run_info(InfoConfig(a.file, a.json)),
    "export-video": lambda a: run_export_video(
        ExportVideoConfig(a.file, a.traj, a.out, a.scale, a.fps, a.frame)
    ),
    "train": run_train,
    "evaluate": run_evaluate,
    "imitate": run_imitate,
    "reward-check": run_reward_check,
    "reproduce": run_reproduce,
    "demo": run_demo,
}


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        COMMANDS[args.command](args)
    except TpilError as e:
        print(f"tpil {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tpil {args.command}: interrupted; nothing half-written was kept", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
