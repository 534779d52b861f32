"""How a gated reward sees an agent's frames: roll out a finished run's kept policy (the ceiling's, say)
and a random policy on a Meta-World task, and print each frame's best cosine with the demonstration's codes
(the representation's FPV code of the frame against the demonstration's TPV codes at the run's action
repeat), every few steps, beside the gate ``xi_r`` that ``tpil imitate`` calibrates.

    python scripts/gate_cosines.py REP POLICY_RUN [--demo-traj traj_0002] [--episodes 2] [--steps 60]

REP: the representation whose codes the reward compares; POLICY_RUN: a ``tpil imitate`` output on
``h+proprio`` or ``h`` (its own representation encodes the frames it acts on). Seeds 40000, 40001, ...
"""

from __future__ import annotations

import argparse

import numpy as np

from tpil.envs import make
from tpil.rl.demo import Encoders, calibrate_xi, load_demo
from tpil.rl.policy import load_imitation, recorded_config, stack_observation, step_observation


def unit(x: np.ndarray) -> np.ndarray:
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rep")
    ap.add_argument("policy_run")
    ap.add_argument("--demo-traj", default="traj_0002")
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--every", type=int, default=5)
    args = ap.parse_args()
    cfg, pol = recorded_config(args.policy_run), load_imitation(args.policy_run)
    repeat = cfg.action_repeat or 1
    enc, own = Encoders(args.rep), Encoders(cfg.run)
    demo = load_demo(enc, "tpv", args.demo_traj, "0", None, repeat)
    codes = unit(demo["h"])
    xi = calibrate_xi(enc, demo["h"], demo["held_out_fpv"], 0.2)
    print(f"gate xi_r {xi:.3f} (the 20th percentile of the held-out experts' cosines)")
    env = make(pol.reward_config["env_id"], observation="fpv", action_repeat=repeat)
    rng = np.random.default_rng(0)
    for behaviour in ("policy", "random"):
        for i in range(args.episodes):
            obs, info = env.reset(seed=40_000 + i)
            seen = None
            best = []
            for _ in range(args.steps):
                frame = np.asarray(obs)[None]
                c = unit(enc.fpv(frame)) @ codes.T
                best.append(f"{c.max():.2f}@{c.argmax()}")
                new = step_observation(cfg, own.fpv, obs, info)
                seen = stack_observation(seen, new, cfg.frame_stack or 1)
                action = (
                    pol.act(seen)[0] if behaviour == "policy" else rng.uniform(-1, 1, env.action_space.shape)
                )
                obs, _, _, _, info = env.step(action)
            print(f"{behaviour} episode {i}: best cosine@demonstration frame, every {args.every} steps: "
                  + " ".join(best[:: args.every]))  # fmt: skip
    env.close()


if __name__ == "__main__":
    main()
