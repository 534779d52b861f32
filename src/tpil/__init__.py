"""tpil: third-person imitation learning with egomotion (Shang & Ryoo, IROS 2021).

``import tpil`` is light: it loads neither PyBullet nor torch. The environments are registered with
Gymnasium when :mod:`tpil.envs` is imported: ``import tpil.envs``, or
``gym.make("tpil.envs:tpil/PandaPick-v0")``.
"""

from __future__ import annotations

from typing import Any

from tpil._version import __version__

__all__ = ["ENV_IDS", "__version__", "register_envs"]


def __getattr__(name: str) -> Any:  # PEP 562: tpil.ENV_IDS imports (and registers) the envs on first use
    if name in ("ENV_IDS", "register_envs"):
        import tpil.envs

        return getattr(tpil.envs, name)
    raise AttributeError(f"module 'tpil' has no attribute {name!r}")
