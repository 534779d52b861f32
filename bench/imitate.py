"""Where an imitation run's time goes, measured in one run: the env's kernels, the env alone, the vector
loop, and PPO with the learned reward, each as a share of what the machine could do.

    python bench/imitate.py [RUN_DIR] [--steps 8192] [--out bench/imitate.json] [--variants "subproc x8"]

Every figure comes from the same process tree, one after the other, on the same machine:

* **kernels**: one 64x64 FPV render, and one env step's physics (10 substeps), timed alone along a
  random-action rollout of ``tpil/PandaPick-v0`` (imitation's settings: auto-grasp, 40-step episodes);
* **one-process loop**: that env stepped with random actions in this process, resets included; reported
  in ms a step and as a ratio to its render plus physics;
* **bare vector loop**: ``SubprocVecEnv`` workers stepping random actions, no encoder and no learner;
* **imitate**: the real ``tpil imitate`` (PPO, the default recipe, the learned reward) in each of
  ``--variants``.

The vector loops and imitate are reported as a share of the one-process loop times the cores (the most a
perfectly parallel loop could reach). RUN_DIR is a trained representation (``tpil train``); without one, a
1-step model is trained on a small collected dataset first (the speed does not depend on the weights).

To compare two versions of the code on one machine, run each checkout in turn, alternately:
``PYTHONPATH=CHECKOUT/src python bench/imitate.py RUN --steps 4096 --variants "subproc x8"``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from tpil.rl.config import ImitateConfig
from tpil.rl.envs import env_kwargs, make_vec_env

try:
    from tpil.rl.envs import available_cores
except ImportError:  # an older checkout, for before-and-after runs

    def available_cores() -> int:
        return len(os.sched_getaffinity(0))


from tpil.rl.imitate import imitate

ENV_ID = "tpil/PandaPick-v0"
EPISODE = 40


def ensure_run(run: str | None, tmp: str) -> str:
    if run:
        return run
    from tpil.data.collect import CollectConfig, collect
    from tpil.train import TrainConfig, train

    data = f"{tmp}/bench.h5"
    collect(CollectConfig(trajectories=5, views=2, size=64, out=data), progress=False)
    train(TrainConfig(data=data, out=f"{tmp}/rep", steps=1, h_views=2), progress=False)
    return f"{tmp}/rep"


def _panda():  # type: ignore[no-untyped-def]
    import gymnasium as gym

    import tpil.envs  # noqa: F401  (registers the ids)

    return gym.make(ENV_ID, image_size=64, max_steps=EPISODE, **env_kwargs(ENV_ID)).unwrapped


def kernels(steps: int, seed: int = 0) -> dict[str, float]:
    """Mean ms of one FPV frame of TinyRenderer and of one step's physics, each timed alone along a random
    rollout (means: the env step's time is their sum, contacts and all). The frame is timed without our
    Python around it (the camera's matrices, the culling of the arm's links), which counts as overhead."""
    from tpil.envs._quiet import pybullet as p

    env = _panda()
    rng = np.random.default_rng(seed)
    render, physics = [], []
    env.reset(seed=seed)
    for t in range(steps):
        if t % EPISODE == 0:
            env.reset(seed=seed + t)
        a = rng.uniform(-1, 1, 4)
        ee, _ = env.robot.ee_pose()
        env.robot.apply_ee(ee + env.ee_step * a[:3], close=bool(a[3] > 0))
        t0 = time.perf_counter()
        env.sim.step()
        physics.append(time.perf_counter() - t0)
        view = env.fpv_camera.view_matrix(*env.robot.hand_pose())
        env.sim._cull(view, env._fpv_projection)
        t0 = time.perf_counter()
        env.sim.client.getCameraImage(
            64,
            64,
            viewMatrix=view,
            projectionMatrix=env._fpv_projection,
            renderer=p.ER_TINY_RENDERER,
            flags=p.ER_NO_SEGMENTATION_MASK,
            shadow=0,
        )
        render.append(time.perf_counter() - t0)
    env.close()
    return {"render_ms": 1e3 * float(np.mean(render)), "physics_ms": 1e3 * float(np.mean(physics))}


def one_process(steps: int, seed: int = 0) -> float:
    """ms per env step of the env alone in this process, random actions, resets included."""
    env = _panda()
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (steps, 4)).astype(np.float32)
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for t in range(steps):
        _, _, term, trunc, _ = env.step(actions[t])
        if term or trunc:
            env.reset()
    dt = time.perf_counter() - t0
    env.close()
    return 1e3 * dt / steps


def vector_loop(n: int, steps: int, seed: int = 0) -> float:
    """Env steps/s of ``n`` ``SubprocVecEnv`` workers with random actions: no encoder, no learner."""
    venv = make_vec_env(ENV_ID, 64, EPISODE, n, seed, "subproc", env_kwargs(ENV_ID))
    rng = np.random.default_rng(seed)
    venv.reset()
    t0 = time.perf_counter()
    for _ in range(steps // n):
        venv.step(rng.uniform(-1, 1, (n, 4)).astype(np.float32))
    dt = time.perf_counter() - t0
    venv.close()
    return (steps // n) * n / dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", nargs="?", default=None)
    ap.add_argument("--steps", type=int, default=8192, help="env steps of each imitate variant")
    ap.add_argument("--env-steps", type=int, default=2000, help="steps of the kernels and the env loops")
    ap.add_argument("--out", default="bench/imitate.json")
    ap.add_argument(
        "--variants", default="subproc x8,subproc x4,dummy x8", help="comma-separated imitate runs"
    )
    ap.add_argument("--encode", default="auto", help="imitate's --encode")
    a = ap.parse_args()
    n_cores = available_cores()
    k = kernels(a.env_steps // 2)
    loop_ms = one_process(a.env_steps)
    ideal = n_cores * 1e3 / loop_ms  # steps/s of the one-process loop times the cores
    rows: dict[str, float] = {"subproc x8 (bare vector loop)": vector_loop(8, a.env_steps)}
    walls: dict[str, float] = {}  # each imitate call's whole wall time: its start (workers) and end too
    with tempfile.TemporaryDirectory() as tmp:
        run = ensure_run(a.run, tmp)
        for name in [v.strip() for v in a.variants.split(",")]:
            vec, _, n_envs = name.partition(" x")
            extra = {"encode": a.encode} if "encode" in ImitateConfig.__dataclass_fields__ else {}
            cfg = ImitateConfig(
                check_episodes=0, run=run, steps=a.steps, n_envs=int(n_envs), vec=vec, **extra,
                eval_every=10**9, eval_episodes=1, final_episodes=1, out=f"{tmp}/imit-{len(walls)}",
            )  # fmt: skip
            t0 = time.perf_counter()
            key = name if name not in walls else f"{name} #{sum(k.startswith(name) for k in walls) + 1}"
            rows[f"{key} (imitate)"] = imitate(cfg, progress=False)["env_steps_per_s"]
            walls[key] = time.perf_counter() - t0
    kernel_ms = k["render_ms"] + k["physics_ms"]
    print(f"kernels: FPV render {k['render_ms']:.2f} ms, physics {k['physics_ms']:.2f} ms a step")
    print(
        f"one-process loop: {loop_ms:.2f} ms a step, resets included = {loop_ms / kernel_ms:.2f}x render + "
        f"physics; x {n_cores} cores = {ideal:.0f} steps/s"
    )
    print(f"{'variant':<34}{'steps/s':>9}{'share':>8}")
    for name, sps in rows.items():
        print(f"{name:<34}{sps:>9.0f}{sps / ideal:>8.2f}")
    for name, w in walls.items():
        print(f"imitate {name}: {w:.0f} s wall for {a.steps} steps, start and end included")
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    machine = f"{platform.processor() or platform.machine()}, {n_cores} cores"
    result = {
        "machine": machine, "steps": a.steps, "env_steps": a.env_steps, "kernels_ms": k,
        "one_process_ms": loop_ms, "step_over_kernels": loop_ms / kernel_ms, "cores": n_cores,
        "ideal_steps_per_s": ideal, "steps_per_s": rows, "imitate_wall_s": walls,
        "share_of_ideal": {n: s / ideal for n, s in rows.items()},
    }  # fmt: skip
    Path(a.out).write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
