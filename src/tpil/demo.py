"""``tpil demo``: the whole pipeline on a small built-in default, in a few minutes on 2 cores."""

from __future__ import annotations

import time
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path
from typing import Any

from tpil import checkpoint as ckpt
from tpil.data.collect import CollectConfig, collect
from tpil.data.summary import format_summary
from tpil.errors import TpilError
from tpil.evaluate import format_table
from tpil.report import ReportConfig, build_report
from tpil.rl.config import ImitateConfig
from tpil.rl.envs import episode_length, evaluate_random
from tpil.rl.imitate import format_result, imitate
from tpil.rl.registry import REWARDS
from tpil.train import TrainConfig, train
from tpil.viz.figures import FiguresConfig, make_figures

# ours 8-d v and multi-view TCN, 1500 steps each on the demo's 30 trajectories: shipped with the package
# (package data), so that `tpil demo` uses them from any folder; the repository's
# results/demos/reps/ours-panda-1500 links to ours
KEPT = str(files("tpil") / "assets" / "ours-panda-1500")
KEPT_TCN = str(files("tpil") / "assets" / "tcn-multi-panda-1500")


@dataclass(frozen=True)
class DemoConfig:
    """``tpil demo``. :param out: where the demo dataset goes. :param runs: where the demo's runs go.
    :param trajectories: Panda trajectories to collect (30: the kept representation's dataset).
    :param steps: training steps of each representation trained here.
    :param ppo_steps: PPO steps (on every measured seed the success rose most between 45k and 60k: fewer
        steps print less).
    :param demo_traj: the test trajectory imitated (the test split's first when the data has no such
        trajectory): of the sweep's five on this data, the one that learns soonest on every PPO seed.
    :param kept: a representation to use instead of training ours, when its fingerprint matches the
        collected data ("" trains it here): the package ships the 1500-step one of the demonstration
        sweep, which the demo's 10 minutes could not train.
    :param kept_tcn: the same for the multi-view TCN it is compared with (the package ships Table III's,
        1500 steps on the same data).
    :param reward: imitation reward (default: tpil imitate's). :param policy_width: policy width (0: the
        paper's 16-16; default: tpil imitate's). :param episodes: final evaluation episodes, each policy.
    :param check_episodes: episodes per behaviour of the reward check before PPO.
    :param seed: PPO's seed (and its evaluation's): BENCHMARKS.md gives the demo's spread over 5 of them."""

    out: str = "data/demo-panda.h5"
    runs: str = "runs/demo"
    trajectories: int = 30
    steps: int = 300
    ppo_steps: int = 60_000
    demo_traj: str = "traj_0021"
    kept: str = KEPT
    kept_tcn: str = KEPT_TCN
    reward: str | None = None
    policy_width: int | None = None
    episodes: int = 40
    check_episodes: int = 6
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("trajectories", "steps", "ppo_steps", "episodes"):
            if getattr(self, name) < 1:
                raise TpilError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")
        if self.trajectories < 5:
            raise TpilError(
                f"--trajectories must be at least 5 (a test split to imitate), got {self.trajectories}"
            )
        if self.reward is not None and self.reward not in REWARDS:
            raise TpilError(f"--reward must be one of {', '.join(REWARDS)}, got {self.reward!r}")
        if self.seed < 0:
            raise TpilError(f"--seed must be 0 or more, got {self.seed}")
        if self.check_episodes < 0 or self.check_episodes == 1:
            raise TpilError(f"--check-episodes must be 0 (no check) or at least 2, got {self.check_episodes}")
        if self.policy_width is not None and self.policy_width < 0:
            raise TpilError(f"--policy-width must be 0 (the paper's) or more, got {self.policy_width}")


def kept_representation(kept: str, data: str) -> str | None:
    """``kept`` when it holds a representation made from data collected as ``data`` was (its fingerprint's
    collect settings and test trajectories), else None."""
    from tpil.reproduce.fingerprints import FINGERPRINT, data_mismatch, fingerprint
    from tpil.train import TrainConfig

    f = Path(kept) / FINGERPRINT
    if not kept or not f.exists() or not (Path(kept) / "model.safetensors").exists():
        return None
    have = ckpt.read_json(f)
    want = fingerprint(data, TrainConfig(data=data, out=kept))["data"]
    return kept if data_mismatch(have["data"], want) is None else None


def _representations(args: DemoConfig, data: str, runs: Path
                     ) -> tuple[tuple[str, str], list[tuple[str, dict[str, Any]]]]:  # fmt: skip
    """Ours and multi-view TCN (each the kept one when it fits, else trained here), with their test
    alignment; the runs' paths (ours, TCN) first."""
    from tpil.evaluate import evaluate_run

    rows: list[tuple[str, dict[str, Any]]] = []
    paths = []
    for name, model, v_dim, kept in (("dual-ae-v8", "dual-ae", 8, args.kept), ("tcn-multi", "tcn-multi", 0,
                                                                              args.kept_tcn)):  # fmt: skip
        run = kept_representation(kept, data)
        if run is not None:
            steps = ckpt.read_json(Path(run) / "fingerprint.json")["train"]["steps"]
            print(f"[demo 2/5] {name}: the kept representation {run} ({steps} steps on this data)")
            result = evaluate_run(run, data, out=str(runs / "eval" / name))
            rows.append((f"{name} ({steps} steps, kept)", result))
        else:
            run = str(runs / name)
            print(f"[demo 2/5] training {name} for {args.steps} steps")
            cfg = TrainConfig(  # fp32 NCHW: the same numbers on any CPU; what imitation was measured on
                data=data, out=run, model=model, v_dim=v_dim, steps=args.steps, eval_every=args.steps,
                precision="fp32", channels_last="off",
            )  # fmt: skip
            rows.append((f"{name} ({args.steps} steps)", train(cfg, overwrite=True)))
        paths.append(run)
    return (paths[0], paths[1]), rows


def run_demo(args: DemoConfig) -> None:
    """The whole pipeline on a small default, in under 10 minutes on 2 cores: collect Panda trajectories,
    take the kept dual AE (8-d v) or train one, evaluate its alignment against multi-view TCN, imitate one
    third-person demonstration with PPO, and compare with a random policy on the same episodes."""
    data, runs = args.out, Path(args.runs)
    clock = _Clock()
    print(f"[demo 1/5] collecting {args.trajectories} Panda trajectories (1 FPV + 9 TPV, 64x64) into {data}")
    summary = collect(CollectConfig(env="panda", trajectories=args.trajectories, views=9, size=64, out=data,
                                    overwrite=True))  # fmt: skip
    print(format_summary(summary))
    clock.lap("collect")
    (ours, tcn), rows = _representations(args, data, runs)
    clock.lap("representations")
    print("[demo 3/5] test-split alignment error (lower is better)")
    print(format_table(rows))
    icfg = ImitateConfig(
        run=ours,
        demo="tpv",
        demo_traj=_demonstration(data, args.demo_traj),
        data=data,
        out=str(runs / "imitate-tpv"),
        reward=args.reward,
        policy_width=args.policy_width,
        steps=args.ppo_steps,
        eval_every=max(args.ppo_steps // 4, 1),
        eval_episodes=min(20, args.episodes),
        final_episodes=args.episodes,
        check_episodes=args.check_episodes,
        seed=args.seed,
    )
    print(
        f"[demo 4/5] PPO from one third-person demonstration ({icfg.demo_traj}, {icfg.reward} reward), "
        f"{args.ppo_steps} steps"
    )
    result = imitate(icfg, overwrite=True)
    clock.lap("imitation")
    print("[demo 5/5] the random policy on the same env and episodes")
    env_id = "tpil/PandaPick-v0"
    rand = evaluate_random(env_id, 64, episode_length(env_id), icfg.final_episodes, icfg.seed + 20_000, icfg)
    print(format_result("random policy", rand))
    width = f", {icfg.policy_width}-{icfg.policy_width} policy" if icfg.policy_width else ""
    label = f"ours (third-person, {icfg.reward}{width})"
    print(format_result(label, result))
    clock.lap("random policy")
    report = _demo_report(runs, data, (ours, tcn), rows, [("random policy", rand), (label, result)], clock)
    print(f"done in {clock}: dataset {data}, runs in {runs}/ (TensorBoard: tensorboard --logdir {runs})")
    print(f"report: {report} (alignment ours {rows[0][1]['alignment_error']:.3f} vs TCN "
          f"{rows[-1][1]['alignment_error']:.3f}; success ours {result['success_rate']:.2f} vs random "
          f"{rand['success_rate']:.2f})")  # fmt: skip


def _demonstration(data: str, wanted: str) -> str:
    """``wanted`` when ``data``'s test split holds it, else that split's first trajectory (said so)."""
    from tpil.data.dataset import open_dataset

    with open_dataset(data) as ds:
        test = ds.split_names("test")
    if wanted in test:
        return wanted
    print(f"[demo 4/5] {data} has no test trajectory {wanted}: imitating {test[0]}, the test split's first")
    return test[0]


class _Clock:
    """The demo's wall time, phase by phase: ``lap(name)`` books the seconds since the last lap."""

    def __init__(self) -> None:
        self.start = self.last = time.perf_counter()
        self.seconds: dict[str, float] = {}

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.seconds[name] = round(now - self.last, 1)
        self.last = now

    def __str__(self) -> str:
        parts = ", ".join(f"{name} {_duration(s)}" for name, s in self.seconds.items())
        return f"{_duration(time.perf_counter() - self.start)} ({parts})"


def _duration(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    return f"{m} min {s} s" if m else f"{s} s"


def _demo_report(runs: Path, data: str, reps: tuple[str, str], rows: list[tuple[str, dict[str, Any]]],
                 imitation: list[tuple[str, dict[str, Any]]], clock: _Clock) -> str:  # fmt: skip
    """The demo's figures (t-SNE of both models, permutations, the replayed imitation episode) and its
    headline numbers in one HTML page, runs/demo/report.html."""
    figures = str(runs / "figures" / "representation")
    make_figures(FiguresConfig(reps[0], figures, compare=reps[1], data=data))
    make_figures(FiguresConfig(str(runs / "imitate-tpv"), str(runs / "figures" / "imitation")))
    headline = [[f"{name}: test alignment error", f"{r['alignment_error']:.4f}"] for name, r in rows]
    headline += [
        [f"{name}: success", f"{r['success_rate']:.2f} ({r['episodes']} episodes)"] for name, r in imitation
    ]
    ckpt.write_json(runs / "demo.json", {"headline": headline})  # the report's headline
    path = str(build_report(ReportConfig(str(runs), data=data))["path"])
    clock.lap("figures and report")
    ckpt.write_json(runs / "demo.json", {"headline": headline, "seconds": clock.seconds})
    return path
