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


def register_envs() -> None:
    """Register the tpil environments with Gymnasium (idempotent)."""
    if "tpil/PandaPick-v0" not in gym.registry:
        gym.register(
            id="tpil/PandaPick-v0",
            entry_point="tpil.envs.panda:PandaPickEnv",
            max_episode_steps=None,
            disable_env_checker=True,
        )
    if "tpil/BlockWorldReach-v0" not in gym.registry:
        gym.register(
            id="tpil/BlockWorldReach-v0",
            entry_point="tpil.envs.blockworld:BlockWorldReachEnv",
            max_episode_steps=None,
            disable_env_checker=True,
        )
