"""Where a finished Meta-World run's kept policy takes the hand: one line every 10 policy steps of a few
episodes, the hand's and the object's positions (Meta-World's own observation, entries 0-2 and 4-6), the
step's reward and the action. On ``--obs state`` physics only; on ``h`` and ``h+proprio`` the first-person
frame is rendered and encoded by the run's representation, as in training (runs whose policy does not
observe its reward's state: the env reward, TemporalOT's).

    python scripts/rollout_positions.py RUN [--episodes 4] [--every 10]

The episodes use seeds 40000, 40001, ... (the datasets use 0..29), at the run's own action repeat.
"""

from __future__ import annotations

import argparse

import numpy as np

from tpil.envs import make
from tpil.rl.demo import Encoders
from tpil.rl.policy import load_imitation, recorded_config, stack_observation, step_observation


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--every", type=int, default=10)
    args = ap.parse_args()
    cfg, pol = recorded_config(args.run), load_imitation(args.run)
    env_id = pol.reward_config["env_id"]
    observation = "state" if cfg.obs == "state" else "fpv"
    env = make(env_id, observation=observation, action_repeat=cfg.action_repeat or 1)
    fpv = None if cfg.obs == "state" else Encoders(cfg.run).fpv
    k = cfg.frame_stack or 1
    np.set_printoptions(precision=3, suppress=True)
    successes = 0
    for i in range(args.episodes):
        obs, info = env.reset(seed=40_000 + i)
        seen = stack_observation(None, step_observation(cfg, fpv, obs, info), k)
        success = None
        for t in range(int(pol.reward_config["episode_length"])):
            action = pol.act(seen)[0]
            obs, reward, _, truncated, info = env.step(action)
            seen = stack_observation(seen, step_observation(cfg, fpv, obs, info), k)
            state = np.asarray(env.unwrapped.inner_observation)
            success = t if success is None and info["is_success"] else success
            if t % args.every == 0:
                print(
                    f"episode {i} step {t:3d}  hand {state[:3]}  object {state[4:7]}  reward {reward:5.2f}  "
                    f"action {np.round(action, 1)}"
                )
            if truncated:
                break
        print(f"episode {i}: first success at step {success}")
        successes += success is not None
    print(f"success in {successes} of {args.episodes} episodes")
    env.close()


if __name__ == "__main__":
    main()
