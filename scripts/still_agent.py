"""Where the ordered reward's pointer leaves a still agent (zero action for the episode's 40 steps, 6
episodes of the reward check's seeds), under each ``--advance`` rule, for the sweep's demonstrations:

    python scripts/still_agent.py results/demos/reps/ours-panda-fig5-1500 data/panda-fig5.h5 traj_0001 ...

Prints one line per demonstration (the pointer's last frame and the learned return, means over episodes)
and writes them to results/still_agent.json (merged with what is there).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from tpil.envs import make
from tpil.rl.demo import Encoders, calibrate_xi, load_demo
from tpil.rl.envs import env_kwargs
from tpil.rl.registry import ADVANCES
from tpil.rl.rewards import make_reward

ENV = "tpil/PandaPick-v0"


def main(rep: str, data: str, trajs: list[str]) -> None:
    enc = Encoders(rep)
    env = make(ENV, image_size=64, max_steps=40, **env_kwargs(ENV)).unwrapped
    out = Path("results/still_agent.json")
    table = json.loads(out.read_text()) if out.exists() else {}
    for t in trajs:
        demo = load_demo(enc, "tpv", t, "0", data)
        xi = calibrate_xi(enc, demo["h"], demo["held_out_fpv"], 0.2)
        ends: dict[str, list[tuple[int, float]]] = {a: [] for a in ADVANCES}
        for seed in range(10_000, 10_006):
            obs, _ = env.reset(seed=seed)
            frames = [obs]
            for _ in range(40):
                obs, *_ = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
                frames.append(obs)
            h = enc.fpv(np.stack(frames))
            for adv in ADVANCES:
                r, p = make_reward("ordered", demo["h"], xi, advance=adv).state_path(h)
                ends[adv].append((int(p[-1]), float(r.sum())))
        row = {"demo_length": len(demo["h"]), "xi_r": xi}
        for adv, v in ends.items():
            row[adv] = {
                "last_frame": float(np.mean([e[0] for e in v])),
                "return": float(np.mean([e[1] for e in v])),
            }
        table[f"{Path(data).stem} {t}"] = row
        print(
            f"{Path(data).stem} {t}: {len(demo['h'])} frames; "
            + ", ".join(
                f"{a}: frame {row[a]['last_frame']:.1f}, return {row[a]['return']:.1f}" for a in ADVANCES
            )
        )
        out.write_text(json.dumps(table, indent=2))
    env.close()


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3:])
