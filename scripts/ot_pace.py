"""What ``ot`` / ``temporal-ot`` pay scripted behaviours of a Meta-World task under each ``--pace``, at the
run's action repeat: the expert, the expert stopped after K of its steps (then still), the hand driven off
to one side, the hand still, and a random policy, each for a whole episode (no end on success), scored
against one demonstration's TPV codes with the representation's FPV codes of the agent's frames.

    python scripts/ot_pace.py REP [--demo-traj traj_0004] [--episodes 3] [--out FILE.json]

A reward worth climbing pays the task done (the expert stopped once it has succeeded) above a partial
approach, and both above the hand still or random. Seeds 50000, 50001, ... (the datasets use 0..29).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from tpil.envs import make, make_expert
from tpil.rl.demo import Encoders, load_demo, run_env_id
from tpil.rl.envs import episode_length
from tpil.rl.presets import env_action_repeat
from tpil.rl.registry import PACES
from tpil.rl.reward_check import rollout
from tpil.rl.rewards.episodic import ot_rewards


class Stopped:
    """The expert for its first ``k`` env steps, then a zero action (Meta-World's hand stays put)."""

    def __init__(self, expert: Any, k: int) -> None:
        self.expert, self.k, self.i = expert, k, 0

    def reset(self) -> None:
        self.expert.reset()
        self.i = 0

    def act(self) -> np.ndarray:
        self.i += 1
        a = np.asarray(self.expert.act(), dtype=np.float32)
        return a if self.i <= self.k else np.zeros_like(a)


class Drive:
    """A fixed action for ``k`` env steps, then still (``action`` zero: the hand never moves)."""

    def __init__(self, action: list[float], k: int = 60) -> None:
        self.action, self.k, self.i = np.asarray(action, dtype=np.float32), k, 0

    def reset(self) -> None:
        self.i = 0

    def act(self) -> np.ndarray:
        self.i += 1
        return self.action if self.i <= self.k else np.zeros_like(self.action)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rep")
    ap.add_argument("--demo-traj", default="traj_0004")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--out")
    a = ap.parse_args()
    enc = Encoders(a.rep)
    env_id = run_env_id(enc)
    k = env_action_repeat(env_id)
    demo = load_demo(enc, "tpv", a.demo_traj, "0", None, k)
    T = episode_length(env_id)  # the agent's steps; the env runs T x K
    env = make(env_id, image_size=enc.size, max_steps=T * k).unwrapped
    expert = make_expert(env)
    behaviours: list[tuple[str, Any, float]] = [("expert", expert, 0.0)]
    behaviours += [
        (f"expert for {n} steps, then still", Stopped(expert, n * k), 0.0) for n in (10, 20, 30, 50)
    ]
    behaviours += [("hand driven off to one side", Drive([1.0, 0.5, -0.3, 0.0]), 0.0),
                   ("still", Drive([0.0, 0.0, 0.0, 0.0]), 0.0), ("random", expert, 1.0)]  # fmt: skip
    rows = []
    for name, actor, p in behaviours:
        rng = np.random.default_rng(0)
        eps = [rollout(env, actor, 50_000 + s, p, rng, stride=k) for s in range(a.episodes)]
        h = [enc.fpv(e["frames"])[1:] for e in eps]
        row: dict[str, Any] = {"behaviour": name, "success": float(np.mean([e["success"] for e in eps]))}
        for kind in ("ot", "temporal-ot"):
            for pace in PACES:
                row[f"{kind} {pace}"] = float(
                    np.mean([ot_rewards(x, demo["h"], kind, pace=pace).sum() for x in h])
                )
        rows.append(row)
        print(f"{name:<34} success {row['success']:.2f}  " + "  ".join(
            f"{c} {row[c]:7.1f}" for c in row if c not in ("behaviour", "success")))  # fmt: skip
    env.close()
    if a.out:
        out = {"rep": a.rep, "env_id": env_id, "demo_traj": demo["name"], "demo_frames": len(demo["h"]),
               "action_repeat": k, "episode_steps": T, "episodes": a.episodes, "rows": rows}  # fmt: skip
        tmp = Path(f"{a.out}.tmp-{os.getpid()}")
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(out, indent=2) + "\n")
        tmp.replace(a.out)


if __name__ == "__main__":
    main()
