"""Milliseconds per frame: Meta-World's cameras through tpil's renderers beside the Panda frame, in one run.

For each camera the env is stepped by its scripted expert and only the render is timed (median over the
frames). Rows: Panda's FPV and a TPV (PyBullet's TinyRenderer); Meta-World's FPV (``gripperPOV``), fixed TPVs
(``corner``, ``topview``) and a free camera of ``--rig random``, each with tpil's renderer (sized to the
image, no shadows, reflections, skybox or multisampling) and with MuJoCo's stock ``mujoco.Renderer``
(the model's 640x480 multisampled buffer, shadows and reflections on), the baseline of the ratio.

    python bench/render.py [--size 64] [--frames 200] [--task reach-v3] [--out results/bench_render.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np


def _median_ms(env: Any, expert: Any, render: Callable[[], np.ndarray], frames: int) -> float:
    """Median render time over ``frames`` frames, the expert acting between them (episodes restart)."""
    env.reset(seed=0)
    expert.reset()
    render()  # warm-up: the renderer's context and buffers
    times = []
    for i in range(frames):
        t0 = time.perf_counter()
        img = render()
        times.append(time.perf_counter() - t0)
        assert img.std() > 0, "a blank frame"
        _, _, term, trunc, _ = env.step(expert.act())
        if term or trunc:
            env.reset(seed=i + 1)
            expert.reset()
    return float(np.median(times) * 1e3)


def panda(size: int, frames: int) -> dict[str, float]:
    from tpil.data.collect import make_env, make_expert

    env = make_env("tpil/PandaPick-v0", size, {})
    expert = make_expert(env)
    out = {
        "panda fpv": _median_ms(env, expert, lambda: env.render_fpv(), frames),
        "panda tpv 0": _median_ms(env, expert, lambda: env.render_tpv([0])[0], frames),
    }
    env.close()
    return out


def _stock(env: Any, size: int, camera: Any) -> Callable[[], np.ndarray]:
    """MuJoCo's stock renderer on the model as Meta-World declares it (its 640x480 buffer, 4x multisampling,
    shadows and reflections)."""
    import mujoco

    model = env.inner.model
    saved = (model.vis.quality.offsamples, model.vis.global_.offwidth, model.vis.global_.offheight)
    model.vis.quality.offsamples, model.vis.global_.offwidth, model.vis.global_.offheight = 4, 640, 480
    r = mujoco.Renderer(model, size, size)
    model.vis.quality.offsamples, model.vis.global_.offwidth, model.vis.global_.offheight = saved

    def render() -> np.ndarray:
        r.update_scene(env.inner.data, camera=camera)
        return np.asarray(r.render())

    render.renderer = r  # type: ignore[attr-defined]
    return render


def metaworld(task: str, size: int, frames: int) -> dict[str, float]:
    import gymnasium as gym

    from tpil.envs import make_expert, resolve

    out: dict[str, float] = {}
    env = gym.make(resolve(f"metaworld/{task}"), image_size=size).unwrapped
    expert = make_expert(env)
    out["metaworld fpv (gripperPOV)"] = _median_ms(env, expert, lambda: env.render_fpv(), frames)
    for k, name in ((0, "corner"), (4, "topview")):
        out[f"metaworld tpv ({name})"] = _median_ms(env, expert, lambda k=k: env.render_tpv([k])[0], frames)
    for cam in ("gripperPOV", "corner"):
        stock = _stock(env, size, cam)
        out[f"metaworld stock renderer ({cam})"] = _median_ms(env, expert, stock, max(10, frames // 5))
        stock.renderer.close()  # type: ignore[attr-defined]
    env.close()
    moving = gym.make(resolve(f"metaworld/{task}"), image_size=size, rig="random").unwrapped
    expert = make_expert(moving)
    out["metaworld tpv (random rig, camera 0)"] = _median_ms(
        moving, expert, lambda: moving.render_tpv([0])[0], frames
    )
    moving.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--task", default="reach-v3")
    ap.add_argument("--out", default="results/bench_render.json")
    a = ap.parse_args()
    ms = {**panda(a.size, a.frames), **metaworld(a.task, a.size, a.frames)}
    for cam in ("gripperPOV", "corner"):
        ours = ms["metaworld fpv (gripperPOV)" if cam == "gripperPOV" else "metaworld tpv (corner)"]
        ms[f"speed-up over the stock renderer ({cam})"] = ms[f"metaworld stock renderer ({cam})"] / ours
    for key, val in ms.items():
        print(f"{key:45s} {val:8.2f}" + ("x" if key.startswith("speed-up") else " ms"))
    record = {"size": a.size, "frames": a.frames, "task": a.task, "ms_per_frame": ms,
              "machine": platform.processor() or platform.machine(), "cores": os.cpu_count(),
              "load_average": os.getloadavg(), "mujoco_gl": os.environ.get("MUJOCO_GL")}  # fmt: skip
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(record, indent=2))


if __name__ == "__main__":
    main()
