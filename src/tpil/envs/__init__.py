"""Environments (PyBullet, Gymnasium API), their camera rigs and oracle experts.

``import tpil`` registers every id in :data:`ENV_IDS`.
"""

from __future__ import annotations

import gymnasium as gym

from tpil.envs._quiet import c_stdout_silenced

with c_stdout_silenced():
    import pybullet  # noqa: F401  (first import prints a banner)

ENV_IDS: dict[str, str] = {
    "panda": "tpil/PandaPick-v0",
    "blockworld": "tpil/BlockWorldReach-v0",
}


ENTRY_POINTS: dict[str, str] = {
    "tpil/PandaPick-v0": "tpil.envs.panda:PandaPickEnv",
    "tpil/BlockWorldReach-v0": "tpil.envs.blockworld:BlockWorldReachEnv",
}


def default_max_steps(env_id: str) -> int:
    """The episode length an env id uses when ``max_steps`` is not given."""
    import inspect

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
