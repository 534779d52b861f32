"""The off-path probe: how a representation's codes behave on frames the expert never showed it.

Every representation trains on expert paths, and its alignment error measures those paths alone; a learning
agent's frames lie off them, and a reward built on the codes is exploited there. The probe replays each
test trajectory's expert (same episode seed) with its hand target displaced by ``d`` centimetres (1, 2, 4,
8; the direction turns by 90 degrees from one trajectory to the next), renders the agent's own camera and
reports:

- **decay**: the Spearman correlation of ``d`` with each displaced frame's best cosine to the expert's own
  FPV codes of that episode (ideal -1: the further off the path, the less alike);
- **false matches**: among the frames displaced by 4 cm or more, from the second half of each run, the share
  whose best cosine to the last 20% of the third-person demonstration (camera 0 of the same trajectory)
  passes the imitation gate ``xi_r`` (the 20th percentile of held-out experts' cosines to the demonstration
  at the same timestep, as ``tpil imitate`` calibrates it). Those are the frames an exploit of a
  frame-level reward lives on (ideal 0). A displaced run that does the task all the same (a wide handle
  grasped off-centre) is left out: its end may rightly match the demonstration's (reported as
  ``far_runs_that_did_the_task``).
- **decay ceiling**: the same Spearman correlation with the cosine replaced by minus the state distance
  (hand and object positions) of each displaced frame to the nearest of the expert's own states: what a
  code that ranked frames exactly by how far off the path they are would score. The first frames of a
  displaced run are still on the path (the hand starts where the expert's does), so the ceiling is
  above -1 (-0.83 on Panda's test trajectories).

An env needs a way to place its hand off the expert's path (:func:`tpil.envs.make_displaced`: Panda in
end-effector control, adapted envs whose adapter gives ``displace``, Meta-World among them).
"""

from __future__ import annotations

from typing import Any, NamedTuple, cast

import numpy as np
from torch import nn

from tpil.data.dataset import open_dataset
from tpil.envs import make, make_displaced

DISPLACEMENTS_CM = (1, 2, 4, 8)
DIRECTIONS = ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))
GATE_QUANTILE = 0.2
FAR_CM = 4
DEMO_END = 0.2  # the demonstration's last 20%


def unit(h: np.ndarray) -> np.ndarray:
    return h / np.maximum(np.linalg.norm(h, axis=-1, keepdims=True), 1e-12)


def time_indexed_gate(demo_h: np.ndarray, others: list[np.ndarray], quantile: float = GATE_QUANTILE) -> float:
    """The ``quantile`` of cos(h of another expert run at step t, demo_h at step t) over runs and steps
    (the demonstration's last code past its end): the gate ``tpil imitate`` calibrates."""
    cos = []
    for h in others:
        t = np.minimum(np.arange(len(h)), len(demo_h) - 1)
        cos.append((unit(h) * unit(demo_h[t])).sum(axis=1))
    return float(np.quantile(np.concatenate(cos), quantile))


def displaced_expert(env: Any, offset: np.ndarray) -> Any | None:
    """The env's expert with its hand ``offset`` (x, y metres, in the table's plane) off its path, or
    None where the env cannot place its hand."""
    return make_displaced(env, (float(offset[0]), float(offset[1]), 0.0))


def _positions(env: Any) -> np.ndarray | None:
    get = getattr(env, "positions", None)
    return None if get is None else get()


class Replay(NamedTuple):
    frames: np.ndarray  # the reset frame first
    positions: np.ndarray | None  # the hand's and object's positions at each frame (None: not given)
    success: bool  # the task was done at some step


def _rollout(env: Any, expert: Any, seed: int, steps: int) -> Replay:
    """``steps`` steps of ``expert`` from the episode ``seed``."""
    obs, info = env.reset(seed=seed)
    expert.reset()
    frames, where, success = [obs], [_positions(env)], bool(info.get("is_success", False))
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(expert.act())
        frames.append(obs)
        where.append(_positions(env))
        success = success or bool(info.get("is_success", False))
        if terminated or truncated:
            break
    positions = None if where[0] is None else np.stack(cast(list[np.ndarray], where))
    return Replay(np.stack(frames), positions, success)


def off_path_probe(model: nn.Module, data: str, embed: Any) -> dict[str, Any] | None:
    """The probe on the test trajectories of ``data`` (None where the env cannot place its hand).
    ``embed(model, frames, view)`` gives codes, as :func:`tpil.evaluate.embed_frames`."""
    from scipy.stats import spearmanr

    with open_dataset(data) as ds:
        env_id, size = ds.env_id, ds.image_size
        kwargs = dict(ds.config.get("env_kwargs") or {})
        test = [ds[n] for n in ds.split_names("test")]
        runs = [(t.name, int(t.attrs["seed"]), np.asarray(t.fpv), np.asarray(t.tpv[0])) for t in test]
    if len(runs) < 2 or env_id == "import":
        return None
    env = make(env_id, image_size=size, **kwargs).unwrapped
    try:
        if displaced_expert(env, np.zeros(2)) is None:
            return None
        own = {n: unit(embed(model, fpv, "fpv")) for n, _, fpv, _ in runs}
        dist, best, gaps, far_pass, did_task = [], [], [], [], 0
        for k, (name, seed, fpv, tpv) in enumerate(runs):
            demo = embed(model, tpv, "tpv")
            gate = time_indexed_gate(demo, [embed(model, f, "fpv") for n, _, f, _ in runs if n != name])
            end = unit(demo[int(len(demo) * (1 - DEMO_END)) :])
            path = _rollout(env, displaced_expert(env, np.zeros(2)), seed, len(fpv) - 1).positions
            for d in DISPLACEMENTS_CM:
                offset = np.asarray(DIRECTIONS[k % len(DIRECTIONS)]) * d / 100.0
                frames, where, success = _rollout(env, displaced_expert(env, offset), seed, len(fpv) - 1)
                h = unit(embed(model, frames, "fpv"))
                best += (h @ own[name].T).max(axis=1).tolist()
                dist += [d] * len(h)
                if where is not None and path is not None:
                    gaps += np.linalg.norm(where[:, None] - path[None], axis=2).min(axis=1).tolist()
                if d >= FAR_CM and success:  # the task done off the path: its end may match rightly
                    did_task += 1
                elif d >= FAR_CM:
                    late = h[len(h) // 2 :]
                    far_pass += ((late @ end.T).max(axis=1) >= gate).tolist()
    finally:
        env.close()
    by_d = {
        str(d): float(np.mean([b for b, x in zip(best, dist, strict=True) if x == d]))
        for d in DISPLACEMENTS_CM
    }
    return {
        "displacements_cm": list(DISPLACEMENTS_CM),
        "decay_spearman": float(spearmanr(dist, best).statistic),
        "decay_ceiling": float(spearmanr(dist, -np.asarray(gaps)).statistic) if gaps else None,
        "false_match_rate": float(np.mean(far_pass)) if far_pass else None,
        "far_runs_that_did_the_task": did_task,
        "best_cosine_by_displacement": by_d,
        "frames": len(best),
        "trajectories": len(runs),
    }
