"""Where a Meta-World imitation step's time goes, measured in one process, one thread, one after the other:

    python bench/metaworld_step.py [RUN_DIR] [--task drawer-open-v3] [--steps 300] [--out FILE.json]

(Not ``bench/metaworld.py``: a script of that name would shadow the ``metaworld`` package.)

* **physics**: the task's env stepped with random actions and the privileged observation (no camera);
* **physics + wrist render**: the same with the 64x64 first-person frame (``gripperPOV``) each step, and
  again with the whole scene drawn (no culling of the geoms outside the camera's view; ``culling_speedup``
  is the whole scene's render time over the culled one's, same image);
* **encoder**: the frozen FPV encoder of RUN_DIR on one frame, and per frame in a batch of 8;
* **SAC update**: one gradient step of SB3's SAC (batch 256, 64-64 actor and critics) on codes of that
  width, with the replay buffer full of random transitions.

The step of ``tpil imitate --algo sac`` (2 envs, ``gradient_steps`` 1: one update per two transitions) costs
about physics + render + encoder + update / 2 per env step; each part is reported in ms and as its share of
that sum, so the shares compare across machines. RUN_DIR defaults to a representation of the task found
under results/ (``results/offpath/mw-clean``: ours 8-d v on drawer-open-v3).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]


def per_step(fn, n: int) -> float:  # type: ignore[no-untyped-def]
    """Seconds per call of ``fn`` over ``n`` calls (after one warm-up call)."""
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


def env_step_seconds(task: str, steps: int, observation: str, cull: bool = True) -> float:
    from tpil.envs import make

    env = make(f"metaworld/{task}", image_size=64, observation=observation)
    env.unwrapped.cams.cull = cull
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def step() -> None:
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        if term or trunc:
            env.reset(seed=int(rng.integers(1 << 30)))

    try:
        return per_step(step, steps)
    finally:
        env.close()


def encoder_seconds(run: str, n: int) -> tuple[float, float, int]:
    from tpil.rl.demo import Encoders

    enc = Encoders(run)
    one = np.random.default_rng(0).integers(0, 255, (1, enc.size, enc.size, 3), dtype=np.uint8)
    eight = np.repeat(one, 8, axis=0)
    with torch.inference_mode():
        return per_step(lambda: enc.fpv(one), n), per_step(lambda: enc.fpv(eight), n) / 8, enc.h_dim


def sac_update_seconds(obs_dim: int, n: int) -> float:
    import gymnasium as gym
    from gymnasium import spaces
    from stable_baselines3 import SAC

    class Codes(gym.Env[np.ndarray, np.ndarray]):
        observation_space = spaces.Box(-np.inf, np.inf, (obs_dim,), dtype=np.float32)
        action_space = spaces.Box(-1, 1, (4,), dtype=np.float32)

        def reset(self, *, seed: int | None = None, options: object = None) -> tuple[np.ndarray, dict]:
            super().reset(seed=seed)
            return np.zeros(obs_dim, np.float32), {}

        def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
            return self.np_random.normal(size=obs_dim).astype(np.float32), 0.0, False, False, {}

    arch = {"net_arch": [64, 64]}
    model = SAC("MlpPolicy", Codes(), batch_size=256, learning_starts=1000, policy_kwargs=arch, seed=0,
                device="cpu", verbose=0)  # fmt: skip
    model.learn(total_timesteps=1001)  # fills the buffer with random transitions and builds the logger
    return per_step(lambda: model.train(gradient_steps=1, batch_size=256), n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", nargs="?", default=str(ROOT / "results" / "offpath" / "mw-clean"))
    ap.add_argument("--task", default="drawer-open-v3")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--out", default=str(ROOT / "results" / "bench_metaworld_step.json"))
    a = ap.parse_args()
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    physics = env_step_seconds(a.task, a.steps, "state")
    rendered = env_step_seconds(a.task, a.steps, "fpv")
    whole = env_step_seconds(a.task, a.steps, "fpv", cull=False)  # every geom drawn, the arm behind too
    enc_one, enc_batched, h_dim = encoder_seconds(a.run, a.steps)
    update = sac_update_seconds(h_dim + 4, a.steps)  # h+proprio: the hand's position and gripper
    parts = {"physics": physics, "wrist render": max(rendered - physics, 0.0), "encoder (one frame)": enc_one,
             "SAC update / 2": update / 2}  # fmt: skip
    total = sum(parts.values())
    for name, s in parts.items():
        print(f"{name:<22} {1000 * s:7.2f} ms  {s / total:6.1%}")
    print(f"{'a SAC env step':<22} {1000 * total:7.2f} ms  ({1 / total:.0f} env steps/s at one thread); "
          f"encoder batched by 8: {1000 * enc_batched:.2f} ms a frame")  # fmt: skip
    speedup = (whole - physics) / max(rendered - physics, 1e-9)
    print(f"wrist render with the whole scene drawn: {1000 * (whole - physics):.2f} ms "
          f"({speedup:.2f}x the culled one's)")  # fmt: skip
    out = {"task": a.task, "run": a.run, "steps": a.steps, "ms": {k: 1000 * v for k, v in parts.items()},
           "share": {k: v / total for k, v in parts.items()}, "encoder_batched_8_ms": 1000 * enc_batched,
           "wrist_render_whole_scene_ms": 1000 * (whole - physics), "culling_speedup": speedup,
           "env_steps_per_s": 1 / total, "wall_s": time.perf_counter() - t0, "machine": platform.processor()
           or platform.machine(), "cpus": os.cpu_count()}  # fmt: skip
    Path(a.out).write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
