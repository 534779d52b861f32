"""tpil: third-person imitation learning with egomotion (Shang & Ryoo, IROS 2021)."""

from tpil.envs import ENV_IDS, register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["ENV_IDS", "__version__", "register_envs"]
