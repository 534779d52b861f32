"""tpil: third-person imitation learning with egomotion (Shang & Ryoo, IROS 2021).

``import tpil`` is light: it loads neither PyBullet nor torch, and registers the environment ids with
Gymnasium (``gym.make("tpil/PandaPick-v0")`` imports PyBullet then). ``tpil.load(run)`` reads a trained
representation (:class:`tpil.api.Representation`).
"""

from __future__ import annotations

from typing import Any

from tpil._version import __version__
from tpil.envs import ENV_IDS, register_envs

__all__ = ["ENV_IDS", "__version__", "load", "register_envs"]


def __getattr__(name: str) -> Any:  # PEP 562: tpil.load imports torch on first use, not on import tpil
    if name == "load":
        from tpil.api import load

        return load
    raise AttributeError(f"module 'tpil' has no attribute {name!r}")
