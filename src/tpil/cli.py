"""``tpil``: one sub-command per pipeline step. Bad input: one line on stderr, exit code 2."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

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
def run_collect(a: argparse.Namespace) -> None:
    from tpil.cliconfig import config_from_args
    from tpil.data.collect import CollectConfig, collect

    summary = collect(config_from_args(CollectConfig, a), progress=not a.quiet)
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

    def __post_init__(self) -> None:
        if self.scale < 1:
            raise TpilError(f"--scale must be at least 1, got {self.scale}")
        if self.fps is not None and not self.fps > 0:
            raise TpilError(f"--fps must be a positive number, got {self.fps}")


def run_export_video(cfg: ExportVideoConfig) -> None:
    from tpil.data.dataset import open_dataset
    from tpil.viz.video import trajectory_grid_frames, write_video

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
def _torchrun(nproc: int) -> None:
    """Run this same ``tpil train`` command under torchrun with ``nproc`` processes on this machine."""
    import subprocess

    argv = sys.argv[1:]
    i = argv.index("--nproc")
    argv = argv[:i] + argv[i + 2 :]
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={nproc}",
           "-m", "tpil.cli", *argv]  # fmt: skip
    code = subprocess.run(cmd).returncode
    if code:
        raise SystemExit(code)


def run_train(a: argparse.Namespace) -> None:
    from tpil.cliconfig import config_from_args
    from tpil.evaluate import format_table
    from tpil.train import TrainConfig, train

    preset = {"recon": False, "permute": "none"} if a.tc_only else {}
    a.__dict__.update(preset)
    cfg = config_from_args(TrainConfig, a)
    if a.nproc < 1:
        raise TpilError(f"--nproc must be at least 1, got {a.nproc}")
    if a.nproc > 1 and "WORLD_SIZE" not in os.environ:
        from tpil.train import uses_h_groups

        h_groups = cfg.h_groups if uses_h_groups(cfg) else 0
        if cfg.groups % a.nproc or h_groups % a.nproc:
            raise TpilError(f"--groups {cfg.groups} and --h-groups {h_groups} must be multiples of {a.nproc} "
                            "(--nproc): each process trains an equal slice of the global batch")  # fmt: skip
        _torchrun(a.nproc)
        return
    result = train(cfg, resume=a.resume, overwrite=a.overwrite, progress=not a.quiet)
    if not result:  # a rank other than 0 of a distributed run: rank 0 reports
        return
    print(format_table([(cfg.out, result)]))
    print(f"run saved in {cfg.out} ({result['train_seconds']:.0f} s)")


def run_evaluate(a: argparse.Namespace) -> None:
    from tpil.cliconfig import config_from_args
    from tpil.evaluate import EvaluateConfig, evaluate_run, format_probes, format_table

    cfg = config_from_args(EvaluateConfig, a)
    rows = [
        (run, evaluate_run(run, cfg.data, cfg.metric, cfg.frames, cfg.split, cfg.probes, cfg.device))
        for run in cfg.runs
    ]
    print(format_table(rows))
    if cfg.probes:
        print(format_probes(rows))
    print(f"{cfg.split} split: alignment = mean |i - nn(i)| / L over trajectories and TPV views "
          "(lower is better)")  # fmt: skip


# --- imitate -----------------------------------------------------------------------------------------
def run_imitate(a: argparse.Namespace) -> None:
    from tpil.cliconfig import config_from_args
    from tpil.rl.config import ImitateConfig
    from tpil.rl.imitate import format_result, imitate

    cfg = config_from_args(ImitateConfig, a)
    result = imitate(cfg, overwrite=a.overwrite, progress=not a.quiet)
    xi = f" (xi_r {result['xi_r']:.3f})" if result["xi_r"] is not None else ""
    label = f"{cfg.demo} demo, {result['config']['reward']} reward{xi}"
    print(format_result(label, result))
    others = ", ".join(f"{name} (step {r['step']}) {r['success_rate']:.2f}"
                       for name, r in result["selections"].items())  # fmt: skip
    print(f"kept the {cfg.select} policy, step {result['best_step']}; every selection: {others}; "
          f"{result['env_steps_per_s']:.0f} env steps/s")  # fmt: skip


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
    from tpil.cliconfig import config_from_args, parse_override
    from tpil.reproduce.command import ReproduceCommand
    from tpil.reproduce.markdown import format_markdown
    from tpil.reproduce.representation import reproduce
    from tpil.train import TrainConfig

    cmd = config_from_args(ReproduceCommand, a)
    overrides = tuple(parse_override(TrainConfig, item) for item in a.set or [])
    TrainConfig(data="-", out="-", **dict(overrides))  # an out-of-range --set is refused before any work
    if cmd.all:
        from tpil.reproduce.plan import reproduce_all

        done = reproduce_all(cmd, overrides)
        if cmd.plan:
            return
        print(f"{done['rows']} rows ({done['ran']} run now) in {done['wall_seconds'] / 60:.0f} min; reports: "
              + ", ".join(done["reports"].values()))  # fmt: skip
        return
    if cmd.table in ("1", "2"):
        cfg = cmd.representation_table(overrides)
        if cmd.plan:
            from tpil.reproduce.plan import show_stage

            show_stage(f"table {cfg.table}", cfg)
            return
        summary = reproduce(cfg)
        print(format_markdown(summary))
        print(f"{cfg.out}/table{cfg.table}.json written ({summary['wall_seconds']:.0f} s)")
        return
    if cmd.table == "demos":
        _reproduce_demos(cmd, overrides)
        return
    from tpil.reproduce.imitation import ImitationTableConfig, reproduce_imitation
    from tpil.reproduce.markdown import format_imitation_table

    cfg3 = ImitationTableConfig(
        table=cmd.table, data=cmd.data_path, out=cmd.out_dir, rep_steps=cmd.imitation_rep_steps,
        ppo_steps=cmd.ppo_budget, seeds=cmd.seeds, best_reward=cmd.best_reward,
        policy_width=cmd.policy_width, force=cmd.force, rows=cmd.rows, fig5_reward=cmd.fig5_reward,
        overrides=overrides, n_envs=cmd.n_envs, eval_episodes=cmd.eval_episodes,
        final_episodes=cmd.final_episodes, fig5_trajectories=cmd.fig5_trajectories,
    )  # fmt: skip
    if cmd.plan:
        from tpil.reproduce.plan import show_stage

        show_stage(f"table {cmd.table}", cfg3)
        return
    s3 = reproduce_imitation(cfg3)
    print(format_imitation_table(s3))
    if cmd.table == "fig5":
        from tpil.viz.reward import plot_fig5

        print(f"wrote {plot_fig5(s3, Path(cmd.out_dir) / 'fig5.png')}")
    print(f"{cmd.out_dir}/{'fig5' if cmd.table == 'fig5' else 'table' + cmd.table}.json written")


def _reproduce_demos(cmd: Any, overrides: tuple[tuple[str, Any], ...]) -> None:
    from tpil.reproduce.demos import DemosTableConfig, pending, reproduce_demos
    from tpil.reproduce.markdown import format_demos_table

    cfg = DemosTableConfig(
        datasets=(cmd.data_path, *cmd.demo_data), out=cmd.out_dir, demos=cmd.demos,
        rep_steps=cmd.imitation_rep_steps, ppo_steps=cmd.ppo_budget, seed=cmd.seeds[0], rows=cmd.rows,
        force=cmd.force, n_envs=cmd.n_envs, eval_episodes=cmd.eval_episodes,
        final_episodes=cmd.final_episodes, overrides=overrides,
    )  # fmt: skip
    if cmd.plan:
        todo = pending(cfg)
        n = len(cfg.selected()) * cfg.demos * len(cfg.datasets)
        print(f"table demos: {n - len(todo)} of {n} recorded; {len(todo)} to run")
        return
    print(format_demos_table(reproduce_demos(cfg)))
    print(f"{cmd.out_dir}/demos.json written")


# --- import / export ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class ExportConfig:
    """``tpil export``. :param format: ftpv (the only one). :param file: the dataset.
    :param dest: a new folder for the frames (PNG, lossless)."""

    format: str
    file: str
    dest: str

    def __post_init__(self) -> None:
        if self.format != "ftpv":
            raise TpilError(f"format: only ftpv can be exported, got {self.format!r}")


def run_import(cfg: object) -> None:
    from tpil.data.importers import ImportConfig, import_dataset

    assert isinstance(cfg, ImportConfig)
    print(format_summary(import_dataset(cfg)))


def run_merge(cfg: object) -> None:
    from tpil.data.merge import MergeConfig, merge

    assert isinstance(cfg, MergeConfig)
    print(format_summary(merge(cfg)))


def run_export(cfg: ExportConfig) -> None:
    from tpil.data.importers import export_ftpv

    n = export_ftpv(cfg.file, cfg.dest)
    print(f"wrote {n} frames into {cfg.dest} (ftpv layout)")


# --- figures -----------------------------------------------------------------------------------------
def run_figures(cfg: object) -> None:
    from tpil.viz.figures import FiguresConfig, make_figures

    assert isinstance(cfg, FiguresConfig)
    facts = make_figures(cfg)
    for name, f in facts.items():
        print(f"{name:<16} {f['path']}")


# --- report ------------------------------------------------------------------------------------------
def run_report(cfg: object) -> None:
    from tpil.report import ReportConfig, build_report

    assert isinstance(cfg, ReportConfig)
    r = build_report(cfg)
    print(f"wrote {r['path']} ({r['bytes'] // 1024} KiB, {r['images']} images; {', '.join(r['sections'])})")


# --- demo --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DemoConfig:
    """``tpil demo``. :param out: where the demo dataset goes. :param runs: where the demo's runs go.
    :param steps: representation training steps. :param ppo_steps: PPO steps.
    :param reward: imitation reward (default: tpil imitate's). :param policy_width: policy width (0: the
    paper's 16-16; default: tpil imitate's). :param episodes: final evaluation episodes, each policy."""

    out: str = "data/demo-panda.h5"
    runs: str = "runs/demo"
    steps: int = 300
    ppo_steps: int = 50_000
    reward: str | None = None
    policy_width: int | None = None
    episodes: int = 40

    def __post_init__(self) -> None:
        from tpil.rl.config import REWARDS

        for name in ("steps", "ppo_steps", "episodes"):
            if getattr(self, name) < 1:
                raise TpilError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")
        if self.reward is not None and self.reward not in REWARDS:
            raise TpilError(f"--reward must be one of {', '.join(REWARDS)}, got {self.reward!r}")
        if self.policy_width is not None and self.policy_width < 0:
            raise TpilError(f"--policy-width must be 0 (the paper's) or more, got {self.policy_width}")


def run_demo(args: DemoConfig) -> None:
    """The whole pipeline on a small default, in a few minutes on 2 cores: collect Panda trajectories,
    train the dual AE (8-d v), evaluate its alignment against multi-view TCN, imitate one third-person
    demonstration with PPO, and compare with a random policy on the same episodes."""
    from tpil.data.collect import CollectConfig, collect
    from tpil.evaluate import format_table
    from tpil.rl.config import ImitateConfig
    from tpil.rl.envs import episode_length, evaluate_random
    from tpil.rl.imitate import format_result, imitate
    from tpil.train import TrainConfig, train

    data, runs = args.out, Path(args.runs)
    print(f"[demo 1/5] collecting 10 Panda trajectories (1 FPV + 9 TPV, 64x64) into {data}")
    summary = collect(CollectConfig(env="panda", trajectories=10, views=9, size=64, out=data, overwrite=True))
    print(format_summary(summary))
    rows = []
    for name, model, v_dim in (("dual-ae-v8", "dual-ae", 8), ("tcn-multi", "tcn-multi", 0)):
        print(f"[demo 2/5] training {name} for {args.steps} steps")
        cfg = TrainConfig(  # fp32 NCHW: the same numbers on any CPU; what imitation was measured on
            data=data, out=str(runs / name), model=model, v_dim=v_dim, steps=args.steps,
            eval_every=args.steps, precision="fp32", channels_last="off",
        )  # fmt: skip
        rows.append((name, train(cfg, overwrite=True)))
    print("[demo 3/5] test-split alignment error (lower is better)")
    print(format_table(rows))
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
    print(
        f"[demo 4/5] PPO from one third-person demonstration ({icfg.reward} reward), {args.ppo_steps} steps"
    )
    result = imitate(icfg, overwrite=True)
    print("[demo 5/5] the random policy on the same env and episodes")
    env_id = "tpil/PandaPick-v0"
    rand = evaluate_random(env_id, 64, episode_length(env_id), icfg.final_episodes, icfg.seed + 20_000, icfg)
    print(format_result("random policy", rand))
    width = f", {icfg.policy_width}-{icfg.policy_width} policy" if icfg.policy_width else ""
    ours = f"ours (third-person, {icfg.reward}{width})"
    print(format_result(ours, result))
    report = _demo_report(runs, data, rows, [("random policy", rand), (ours, result)])
    print(f"done: dataset {data}, runs in {runs}/ (TensorBoard: tensorboard --logdir {runs})")
    print(f"report: {report} (alignment ours {rows[0][1]['alignment_error']:.3f} vs TCN "
          f"{rows[1][1]['alignment_error']:.3f}; success ours {result['success_rate']:.2f} vs random "
          f"{rand['success_rate']:.2f})")  # fmt: skip


def _demo_report(runs: Path, data: str, rows: list[tuple[str, dict[str, Any]]],
                 imitation: list[tuple[str, dict[str, Any]]]) -> str:  # fmt: skip
    """The demo's figures (t-SNE of both models, permutations, the replayed imitation episode) and its
    headline numbers in one HTML page, runs/demo/report.html."""
    from tpil import checkpoint as ckpt
    from tpil.report import ReportConfig, build_report
    from tpil.viz.figures import FiguresConfig, make_figures

    make_figures(FiguresConfig(str(runs / "dual-ae-v8"), str(runs / "figures" / "representation"),
                               compare=str(runs / "tcn-multi")))  # fmt: skip
    make_figures(FiguresConfig(str(runs / "dual-ae-v8" / "imitate-tpv"), str(runs / "figures" / "imitation")))
    headline = [[f"{name}: test alignment error", f"{r['alignment_error']:.4f}"] for name, r in rows]
    headline += [
        [f"{name}: success", f"{r['success_rate']:.2f} ({r['episodes']} episodes)"] for name, r in imitation
    ]
    ckpt.write_json(runs / "demo.json", {"headline": headline})
    return str(build_report(ReportConfig(str(runs), data=data))["path"])


# --- entry point -------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """Every sub-command's flags come from its config dataclass (tpil.cliconfig); only the flags that
    are not settings of the result (``--overwrite``, ``--resume``, ``--quiet``, ``--set``) are added here."""
    from tpil import __version__
    from tpil.cliconfig import add_config_args
    from tpil.data.collect import CollectConfig
    from tpil.data.importers import ImportConfig
    from tpil.data.merge import MergeConfig
    from tpil.evaluate import EvaluateConfig
    from tpil.report import ReportConfig
    from tpil.reproduce.command import ReproduceCommand
    from tpil.rl.config import ImitateConfig, RewardCheckConfig
    from tpil.train import TrainConfig
    from tpil.viz.figures import FiguresConfig

    ap = _Parser(prog="tpil", description="Third-person imitation learning with egomotion.")
    ap.add_argument("--version", action="version", version=f"tpil {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def command(name: str, cls: type, help_text: str, positional: tuple[str, ...] = (), **kw: Any) -> Any:
        p = sub.add_parser(name, help=help_text, description=help_text)
        add_config_args(p, cls, positional=positional, **kw)
        return p

    quiet = {"action": "store_true", "help": "no progress bar"}
    overwrite = {"action": "store_true", "help": "replace an output written by tpil (never an input)"}
    what = "record expert trajectories (FPV + TPV) into an HDF5 dataset"
    c = command("collect", CollectConfig, what, ("env",), required=("out",))
    c.add_argument("--quiet", **quiet)
    command("info", InfoConfig, "summarise a dataset", ("file",))
    command(
        "export-video", ExportVideoConfig, "write an mp4/GIF grid of all views of one trajectory", ("file",)
    )
    t = command("train", TrainConfig, "train a representation (dual AE or TCN) on a dataset's train split")
    t.add_argument("--nproc", type=int, default=1, help="processes (torchrun on this machine; default 1)")
    t.add_argument("--tc-only", action="store_true", help="L_tc alone (Table II): --no-recon --permute none")
    t.add_argument("--resume", action="store_true", help="continue the run in --out up to --steps")
    t.add_argument("--overwrite", **overwrite)
    t.add_argument("--quiet", **quiet)
    command("evaluate", EvaluateConfig, "alignment error of trained runs on the test split", ("runs",))
    m = command("imitate", ImitateConfig, "PPO from one demonstration with the embedding reward", ("run",))
    m.add_argument("--overwrite", **overwrite)
    m.add_argument("--quiet", **quiet)
    rc = command("reward-check", RewardCheckConfig, "score expert, noisy and random rollouts with the "
                 "learned reward", ("run",))  # fmt: skip
    rc.add_argument("--overwrite", **overwrite)
    r = command("reproduce", ReproduceCommand, "train and evaluate every row of a paper table")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="a tpil train field for every row")
    imp = command("import", ImportConfig, "read synchronized multi-view recordings into a tpil dataset",
                  ("format", "src"), required=("out",))  # fmt: skip
    imp.add_argument("--quiet", **quiet)
    command("merge", MergeConfig, "join the shards of one collection (collect --shard i/n)", ("files",),
            required=("out",))  # fmt: skip
    command("export", ExportConfig, "write a tpil dataset as folders of frames (ftpv layout)",
            ("format", "file", "dest"))  # fmt: skip
    what = "draw the figures of a training run, an imitation run or results"
    command("figures", FiguresConfig, what, ("path",))
    command("report", ReportConfig, "write one self-contained HTML page of a results folder", ("results",))
    command("demo", DemoConfig, "run the pipeline end to end on a small built-in default")
    return ap


def _configured(cls: type, run: Callable[[Any], None]) -> Callable[[argparse.Namespace], None]:
    from tpil.cliconfig import config_from_args

    return lambda a: run(config_from_args(cls, a))


def _configured_lazy(entry: str, run: Callable[[Any], None]) -> Callable[[argparse.Namespace], None]:
    """As :func:`_configured`, for a config class imported only when the command runs."""

    def go(a: argparse.Namespace) -> None:
        import importlib

        module, _, name = entry.partition(":")
        _configured(getattr(importlib.import_module(module), name), run)(a)

    return go


COMMANDS: dict[str, Callable[[argparse.Namespace], None]] = {
    "collect": run_collect,
    "info": _configured(InfoConfig, run_info),
    "export-video": _configured(ExportVideoConfig, run_export_video),
    "train": run_train,
    "evaluate": run_evaluate,
    "imitate": run_imitate,
    "reward-check": run_reward_check,
    "reproduce": run_reproduce,
    "import": _configured_lazy("tpil.data.importers:ImportConfig", run_import),
    "export": _configured(ExportConfig, run_export),
    "merge": _configured_lazy("tpil.data.merge:MergeConfig", run_merge),
    "figures": _configured_lazy("tpil.viz.figures:FiguresConfig", run_figures),
    "report": _configured_lazy("tpil.report:ReportConfig", run_report),
    "demo": _configured(DemoConfig, run_demo),
}


_default_unraisable = sys.unraisablehook


def _quiet_unraisable(u: Any) -> None:
    """An interrupt that lands inside PyBullet's client constructor leaves a half-built client whose
    ``__del__`` fails at exit; that is not an error of the run, so it prints nothing (others still do)."""
    if "BulletClient.__del__" in repr(getattr(u, "object", "")):
        return
    _default_unraisable(u)


class Terminated(KeyboardInterrupt):
    """SIGTERM, unwinding like Ctrl-C."""


def _terminate(signum: int, frame: object) -> None:
    """SIGTERM (a batch system stopping the job) unwinds like Ctrl-C, so temporary files are removed."""
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:
    import signal

    args = build_parser().parse_args(argv)
    signal.signal(signal.SIGTERM, _terminate)
    sys.unraisablehook = _quiet_unraisable
    try:
        COMMANDS[args.command](args)
    except TpilError as e:
        print(f"tpil {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        print(f"tpil {args.command}: interrupted; nothing half-written was kept", file=sys.stderr)
        return 143 if isinstance(e, Terminated) else 130
    return 0


def entry() -> None:
    """The ``tpil`` command. After an interrupt every command has already removed what it had half-written
    (its ``finally`` blocks ran before ``main`` returned), so the process ends at once with 130 (or 143):
    CPython keeps a flag when a KeyboardInterrupt passes through certain C-level calls (measured: 1 in 5
    Ctrl-Cs landing 0.6-0.85 s into ``imitate``) and then ends the process by SIGINT after the exception
    was handled, whatever ``main`` returned."""
    import atexit
    import os

    code = main()
    if code in (130, 143):
        try:  # what a normal exit would run: multiprocessing joins its workers and frees its semaphores
            atexit._run_exitfuncs()
        except KeyboardInterrupt:
            pass
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    entry()
