"""``tpil imitate``'s presets (``--preset``: the reward, its rules and the policy's width) and each env's
discount. Light on imports, like the configs that read them."""

from __future__ import annotations

from tpil.envs import adapter_of
from tpil.rl.registry import ORDERED_RULES

# ``--preset``: the reward and policy width a preset gives when ``--reward`` / ``--policy-width`` are not set.
# ``default`` is the best recipe measured (docs/imitation.md); ``paper`` the paper's (section IV-D: the
# thresholded time-indexed reward, an MLP as wide as its input).
PRESETS: dict[str, dict[str, object]] = {
    "default": {"reward": "ordered", "advance": "furthest", "policy_width": 64},
    "paper": {"reward": "paper", "policy_width": 0},
}


def preset_help() -> str:
    """``--preset``'s help, from :data:`PRESETS`: what each one sets."""

    def words(p: dict[str, object]) -> str:
        width = p["policy_width"]
        rules = ", ".join(f"{k.replace('_', '-')} {v}" for k, v in p.items() if k in ORDERED_RULES)
        return (f"the {p['reward']} reward{f' ({rules})' if rules else ''}, "
                f"{f'a {width}-{width} policy' if width else 'a policy as wide as its input'}")  # fmt: skip

    return (
        "default: the best recipe measured, "
        + words(PRESETS["default"])
        + "; paper: the paper's, "
        + words(PRESETS["paper"])
        + ". --reward, --policy-width and the ordered rules override it"
    )


# PPO's discount per env, matched to its episode length: Panda's 40-step episodes learn with 0.95 (the
# ladder's setting); the block world's 100-step episodes, where the expert needs up to 59 steps, with 0.99
# (PPO on the privileged state, 3 seeds, 5e4 steps: 0.89 +- 0.01 with 0.95, 0.92 +- 0.04 with 0.99).
ENV_GAMMA = {"tpil/PandaPick-v0": 0.95, "tpil/BlockWorldReach-v0": 0.99}
DEFAULT_GAMMA = 0.95


def env_gamma(env_id: str, requested: float | None = None) -> float:
    """``requested`` when given, else the env's discount (:data:`ENV_GAMMA`, or an adapted env's own)."""
    if requested is not None:
        return float(requested)
    adapter = adapter_of(env_id)  # registers an adapted env not yet known to this process
    return adapter.gamma if adapter is not None else ENV_GAMMA.get(env_id, DEFAULT_GAMMA)


# The policy's observation per env when ``--obs`` is not given. The block world adds the player's own
# position and heading to ``h``: one first-person frame of a plain arena does not say where the player is
# or faces, and with them the env-reward ceiling on ours' ``h`` rose from 0.39 +- 0.21 to 0.70 +- 0.07 (PPO,
# 5e4 steps, 3 seeds) and to 0.74 at 1e5 steps (docs/blockworld.md). Panda keeps the paper's ``h``.
ENV_OBS = {"tpil/BlockWorldReach-v0": "h+proprio"}
DEFAULT_OBS = "h"


def env_obs(env_id: str, requested: str | None = None) -> str:
    """``requested`` when given, else the env's observation (:data:`ENV_OBS`, an adapted env's own, else
    ``h``)."""
    if requested is not None:
        return requested
    adapter = adapter_of(env_id)
    if adapter is not None and adapter.obs is not None:
        return adapter.obs
    return ENV_OBS.get(env_id, DEFAULT_OBS)


def env_action_repeat(env_id: str, requested: int | None = None) -> int:
    """``requested`` when given, else the env's action repeat (an adapted env's own, else 1)."""
    if requested is not None:
        return int(requested)
    adapter = adapter_of(env_id)
    return adapter.action_repeat if adapter is not None else 1


DEFAULT_LOG_STD_INIT = -1.0


def env_frame_stack(env_id: str, obs: str, requested: int | None = None) -> int:
    """``requested`` when given, else the env's frame stack on an image observation (an adapted env's own,
    else 1); the privileged state (``obs`` ``state``) keeps 1."""
    if requested is not None:
        return int(requested)
    adapter = adapter_of(env_id)
    return adapter.frame_stack if adapter is not None and obs != "state" else 1


def env_log_std_init(env_id: str, requested: float | None = None) -> float:
    """``requested`` when given, else the env's initial log standard deviation (an adapted env's own, else
    :data:`DEFAULT_LOG_STD_INIT`)."""
    if requested is not None:
        return float(requested)
    adapter = adapter_of(env_id)
    own = adapter.log_std_init if adapter is not None else None
    return DEFAULT_LOG_STD_INIT if own is None else own
