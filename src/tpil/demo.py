"""``tpil demo``: the whole pipeline on a small built-in default, in a few minutes on 2 cores."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tpil import checkpoint as ckpt
from tpil.data.collect import CollectConfig, collect
from tpil.data.summary import format_summary
from tpil.errors import TpilError
from tpil.evaluate import format_table
from tpil.report import ReportConfig, build_report
from tpil.rl.config import REWARDS, ImitateConfig
from tpil.rl.envs import episode_length, evaluate_random
from tpil.rl.imitate import format_result, imitate
from tpil.train import TrainConfig, train
from tpil.viz.figures import FiguresConfig, make_figures


@dataclass(frozen=True)
class DemoConfig:
    """``tpil demo``. :param out: where the demo dataset goes. :param runs: where the demo's runs go.
    :param steps: representation training steps. :param ppo_steps: PPO steps.
    :param reward: imitation reward (default: tpil imitate's). :param policy_width: policy width (0: the
    paper's 16-16; default: tpil imitate's). :param episodes: final evaluation episodes, each policy.
    :param check_episodes: episodes per behaviour of the reward check before PPO."""

    out: str = "data/demo-panda.h5"
    runs: str = "runs/demo"
    steps: int = 300
    ppo_steps: int = 50_000
    reward: str | None = None
    policy_width: int | None = None
    episodes: int = 40
    check_episodes: int = 6

    def __post_init__(self) -> None:
        for name in ("steps", "ppo_steps", "episodes"):
            if getattr(self, name) < 1:
                raise TpilError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")
        if self.reward is not None and self.reward not in REWARDS:
            raise TpilError(f"--reward must be one of {', '.join(REWARDS)}, got {self.reward!r}")
        if self.check_episodes < 0 or self.check_episodes == 1:
            raise TpilError(f"--check-episodes must be 0 (no check) or at least 2, got {self.check_episodes}")
        if self.policy_width is not None and self.policy_width < 0:
            raise TpilError(f"--policy-width must be 0 (the paper's) or more, got {self.policy_width}")


def run_demo(args: DemoConfig) -> None:
    """The whole pipeline on a small default, in a few minutes on 2 cores: collect Panda trajectories,
    train the dual AE (8-d v), evaluate its alignment against multi-view TCN, imitate one third-person
    demonstration with PPO, and compare with a random policy on the same episodes."""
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
        check_episodes=args.check_episodes,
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
    make_figures(FiguresConfig(str(runs / "dual-ae-v8"), str(runs / "figures" / "representation"),
                               compare=str(runs / "tcn-multi")))  # fmt: skip
    make_figures(FiguresConfig(str(runs / "dual-ae-v8" / "imitate-tpv"), str(runs / "figures" / "imitation")))
    headline = [[f"{name}: test alignment error", f"{r['alignment_error']:.4f}"] for name, r in rows]
    headline += [
        [f"{name}: success", f"{r['success_rate']:.2f} ({r['episodes']} episodes)"] for name, r in imitation
    ]
    ckpt.write_json(runs / "demo.json", {"headline": headline})
    return str(build_report(ReportConfig(str(runs), data=data))["path"])
