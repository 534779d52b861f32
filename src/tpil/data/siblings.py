"""Off-path siblings (``tpil collect --off-path N``): beside each train trajectory, N more from the same
episode seed with the expert's hand off its path, and the jobs that record them after their trajectory."""

from __future__ import annotations

from typing import Any

import numpy as np

from tpil.envs import make_displaced
from tpil.errors import TpilError

# (episode seed, views, frames kept after success, expert noise, off-path variant or None for the expert)
Job = tuple[int, int, int | None, float, dict[str, Any] | None]


def off_path_variant(seed: int, k: int) -> dict[str, Any]:
    """Sibling ``k`` (1, 2, ...) of the trajectory seeded ``seed``: odd ``k`` displaced 2-10 cm for the
    whole episode, even ``k`` wandering 4-10 cm off for 5-15 steps, then recovering. The direction is
    uniform in the table's plane, with 0-3 cm upwards (never into the table)."""
    rng = np.random.default_rng([seed, k])
    wander = k % 2 == 0
    size = rng.uniform(0.04, 0.10) if wander else rng.uniform(0.02, 0.10)
    angle = rng.uniform(0.0, 2.0 * np.pi)
    offset = [size * np.cos(angle), size * np.sin(angle), rng.uniform(0.0, 0.03)]
    return {"variant": "wander" if wander else "displaced", "offset": [float(x) for x in offset],
            "recover_after": int(rng.integers(5, 16)) if wander else None}  # fmt: skip


def check_displaced(env: Any, env_id: str, off_path: int) -> None:
    """Refuse ``--off-path`` for an env that cannot place its hand (closing ``env``)."""
    if off_path and make_displaced(env, (0.0, 0.0, 0.0)) is None:
        env.close()
        raise TpilError(f"--off-path: {env_id} cannot place its hand off the expert's path; leave it at 0")


def expert_for(env: Any, expert: Any, variant: dict[str, Any] | None) -> Any:
    """The expert that records a job: the env's own, or its displaced one for a sibling."""
    if variant is None:
        return expert
    off = make_displaced(env, variant["offset"], variant["recover_after"])
    if off is None:
        raise TpilError("--off-path: this env cannot place its hand off the expert's path")
    return off


def sibling_attrs(variant: dict[str, Any] | None, expert_name: str) -> dict[str, Any]:
    """A sibling's own attributes (none for an expert trajectory)."""
    if variant is None:
        return {}
    return {"variant": variant["variant"], "sibling": expert_name, "offset": variant["offset"]}


def plan(indices: list[int], seed: int, views: int, after: int | None, noise: float, off_path: int,
         split: dict[str, str]) -> list[tuple[str, int, Job]]:  # fmt: skip
    """(name, trajectory index, job) of every trajectory a run records, each train trajectory's
    ``off_path`` siblings after it."""
    out: list[tuple[str, int, Job]] = []
    for i in indices:
        name, s = f"traj_{i:04d}", seed + i
        out.append((name, i, (s, views, after, noise, None)))
        if split[name] == "train":
            for k in range(1, off_path + 1):
                out.append((f"{name}_off{k}", i, (s, views, after, 0.0, off_path_variant(s, k))))
    return out
