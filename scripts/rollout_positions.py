"""Where a finished Meta-World ceiling run's kept policy (``tpil imitate --obs state``) takes the hand: one
line every 10 policy steps of a few episodes, the hand's and the object's positions (Meta-World's own
observation, entries 0-2 and 4-6), the step's reward and the action. Physics only.

    python scripts/rollout_positions.py RUN [--episodes 4] [--every 10]

The episodes use seeds 40000, 40001, ... (the datasets use 0..29), at the run's own action repeat.
"""

from __future__ import annotations

import argparse

import numpy as np

from tpil.envs import make
from tpil.rl.policy import load_imitation, recorded_config


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--every", type=int, default=10)
    args = ap.parse_args()
    cfg, pol = recorded_config(args.run), load_imitation(args.run)
    if cfg.obs != "state":
        raise SystemExit(f"{args.run}: trained on {cfg.obs}; this script replays --obs state runs")
    env_id = pol.reward_config["env_id"]
    env = make(env_id, observation="state", action_repeat=cfg.action_repeat or 1).unwrapped
    np.set_printoptions(precision=3, suppress=True)
    for i in range(args.episodes):
        obs, info = env.reset(seed=40_000 + i)
        success = None
        for t in range(int(pol.reward_config["episode_length"])):
            action = pol.act(np.asarray(obs, np.float32)[None])[0]
            obs, reward, _, truncated, info = env.step(action)
            success = t if success is None and info["is_success"] else success
            if t % args.every == 0:
                print(
                    f"episode {i} step {t:3d}  hand {obs[:3]}  object {obs[4:7]}  reward {reward:5.2f}  "
                    f"action {np.round(action, 1)}"
                )
            if truncated:
                break
        print(f"episode {i}: first success at step {success}")
    env.close()


if __name__ == "__main__":
    main()
