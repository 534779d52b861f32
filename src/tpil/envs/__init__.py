"""Environments (PyBullet, Gymnasium API), their camera rigs and oracle experts.

Importing this package (or ``tpil``) registers every id in :data:`ENV_IDS` with Gymnasium, by string entry
points: PyBullet is imported only when an env is made.
"""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass
from typing import Any

import gymnasium as gym


@dataclass(frozen=True)
class EnvEntry:
    """One environment: its Gymnasium id, its class and its oracle expert (``module:Name`` entry points,
    imported only when used)."""

    env_id: str
    entry_point: str
    expert: str


ENVS: dict[str, EnvEntry] = {
    "panda": EnvEntry("tpil/PandaPick-v0", "tpil.envs.panda:PandaPickEnv", "tpil.envs.panda:PandaPickExpert"),
    "blockworld": EnvEntry(
        "tpil/BlockWorldReach-v0",
        "tpil.envs.blockworld:BlockWorldReachEnv",
        "tpil.envs.blockworld:BlockWorldExpert",
    ),
}
ENV_IDS: dict[str, str] = {name: e.env_id for name, e in ENVS.items()}
ENTRY_POINTS: dict[str, str] = {e.env_id: e.entry_point for e in ENVS.values()}


def _load(entry_point: str) -> Any:
    module, _, name = entry_point.partition(":")
    return getattr(importlib.import_module(module), name)


def env_class(env_id: str) -> Any:
    """The class registered for ``env_id`` (imports its module)."""
    if env_id not in ENTRY_POINTS:
        raise ValueError(f"unknown environment {env_id!r}; known: {', '.join(ENTRY_POINTS)}")
    return _load(ENTRY_POINTS[env_id])


def make_expert(env: Any) -> Any:
    """The oracle expert of an (unwrapped) tpil env, found through :data:`ENVS`."""
    for entry in ENVS.values():
        if isinstance(env, _load(entry.entry_point)):
            return _load(entry.expert)(env)
    raise ValueError(f"no oracle expert for {type(env).__name__}; add its env to tpil.envs.ENVS")


def default_max_steps(env_id: str) -> int:
    """The episode length an env id uses when ``max_steps`` is not given."""

    from gymnasium.envs.registration import load_env_creator

    spec = gym.spec(env_id)
    if "max_steps" in spec.kwargs:
        return int(spec.kwargs["max_steps"])
    ep = spec.entry_point
    creator = load_env_creator(ep) if isinstance(ep, str) else ep
    if creator is None:
        raise ValueError(f"{env_id} has no entry point")
    return int(inspect.signature(creator).parameters["max_steps"].default)


def register_envs() -> None:
    """Register the tpil environments with Gymnasium (idempotent)."""
    for env_id, entry_point in ENTRY_POINTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=None, disable_env_checker=True)


register_envs()
