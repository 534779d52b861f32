"""The registry of ``--reward``: every reward's name, help line and the settings only it uses
(:class:`RewardSpec`), the ordered reward's rules and orca's temperature, and how a config's reward
settings are checked and resolved. ``tpil.rl.config`` (the commands' configs) and ``tpil.rl.rewards`` (the
mathematics) read it; light on imports, like the configs."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from tpil.errors import TpilError


@dataclass(frozen=True)
class RewardSpec:
    """One ``--reward``: its name, the line ``--help`` and docs/imitation.md show, the settings only it
    uses (refused with any other reward), and what kind of reward it is.

    :param gated: uses the calibrated ``xi_r`` (``--xi-r``, ``--xi-quantile``).
    :param stateful: carries a state from step to step (:meth:`tpil.rl.rewards.Reward.step`).
    :param episodic: known when the episode ends (:mod:`tpil.rl.rewards.episodic`)."""

    name: str
    summary: str
    options: tuple[str, ...] = ()
    gated: bool = False
    stateful: bool = False
    episodic: bool = False


# Every reward, in the order --help lists them: the one registry the help, the docs' table (checked by
# tests/test_rl.py) and the bad-input messages read.
REWARD_SPECS = (
    RewardSpec(
        "paper",
        "the paper's: 1 when the cosine with the demonstration's frame at the same time "
        "passes xi_r (section IV-D)",
        gated=True,
    ),  # fmt: skip
    RewardSpec("cosine", "the cosine with the demonstration's frame at the same time (dense)"),
    RewardSpec(
        "progress",
        "minus the share of the demonstration still ahead of the frame nearest the agent's, gated by xi_r",
        gated=True,
    ),  # fmt: skip
    RewardSpec(
        "ordered",
        "minus the share ahead of a pointer that covers the demonstration in order, at "
        "most --window frames a step, gated by xi_r",
        ("window", "gate", "advance", "off_gate"),
        gated=True,
        stateful=True,
    ),  # fmt: skip
    RewardSpec(
        "orca",
        "ORCA's ordered coverage: the probability that every demonstration frame was "
        "matched in order and the agent is at its end (no gate)",
        ("tau",),
        stateful=True,
    ),  # fmt: skip
    RewardSpec(
        "ot",
        "minus each frame's cost under the optimal transport of the episode onto the "
        "demonstration (ROT), paid when the episode ends",
        ("pace",),
        episodic=True,
    ),  # fmt: skip
    RewardSpec(
        "temporal-ot",
        "ot with the plan kept near the diagonal in time (TemporalOT)",
        ("pace",),
        episodic=True,
    ),  # fmt: skip
    RewardSpec("goal", "minus the code's distance to the demonstration's goal code (XIRL)"),
    RewardSpec("env", "the env's own dense reward (privileged): the ceiling, not imitation"),
)
SPECS = {s.name: s for s in REWARD_SPECS}
REWARDS = tuple(SPECS)
LEARNED_REWARDS = tuple(s.name for s in REWARD_SPECS if s.name != "env")
STATEFUL = tuple(s.name for s in REWARD_SPECS if s.stateful)
EPISODIC = tuple(s.name for s in REWARD_SPECS if s.episodic)
THRESHOLDED = tuple(s.name for s in REWARD_SPECS if s.gated)


def reward_help(default: str | None, learned_only: bool = False) -> str:
    """``--reward``'s help, from :data:`REWARD_SPECS`: every reward with its line (and ``default`` in
    words, where the flag's own default does not say it)."""
    specs = [s for s in REWARD_SPECS if not (learned_only and s.name == "env")]
    return "; ".join(f"{s.name}: {s.summary}" for s in specs) + (f". Default: {default}" if default else ".")


ORDERED_WINDOW = 3  # the default --window of the ordered reward (docs/imitation.md, "The ordered reward")
ADVANCES = ("nearest", "furthest")  # --advance of the ordered reward: where a gated step moves the pointer
OFF_GATES = ("penalty", "hold")  # --off-gate of the ordered reward: what a frame that passes no gate earns
ORDERED_RULES = {"advance": "nearest", "off_gate": "penalty"}  # the ordered reward's rules when not given
# --pace of ot and temporal-ot: an episode longer than the demonstration meets it spread over the episode's
# length (stretch, the first rule) or at its own pace, its last frame held (hold; docs/imitation.md, "ot")
PACES = ("stretch", "hold")
OT_PACE = "stretch"
# the rules with a fixed set of values: their choices, and what each is when neither flag nor preset sets it
RULE_CHOICES = {"advance": ADVANCES, "off_gate": OFF_GATES, "pace": PACES}
RULE_DEFAULTS = {**ORDERED_RULES, "pace": OT_PACE}
ORCA_TAU = 1.0  # --tau of the orca reward, ORCA's own: p = exp(-(1 - cos) / tau) (docs/imitation.md, "orca")


def resolve_reward_options(cfg: Any, kinds: tuple[str, ...], preset: dict[str, object] | None = None) -> None:
    """The settings only some rewards use (:attr:`RewardSpec.options`: ``--window``, ``--gate``,
    ``--advance``, ``--off-gate``, ``--tau``, ``--pace``) on a frozen config whose rewards are ``kinds``:
    refused when given (not their default) and none of its rewards uses them, resolved to the preset's (or
    the built-in) value when one does. The resolved values are the recorded ones."""
    defaults = {f.name: f.default for f in fields(cfg)}
    for name in sorted({o for s in REWARD_SPECS for o in s.options}):
        users = [s.name for s in REWARD_SPECS if name in s.options]
        if not set(users) & set(kinds):
            if getattr(cfg, name) != defaults[name]:
                raise TpilError(f"--{name.replace('_', '-')} is a setting of the {' and '.join(users)} "
                                f"reward; --reward {kinds[0]} has none: drop it or use --reward "
                                f"{users[0]}")  # fmt: skip
            continue
        if name in RULE_CHOICES:
            value = getattr(cfg, name)
            if value is None:
                value = (preset or {}).get(name, RULE_DEFAULTS[name])
            allowed = RULE_CHOICES[name]
            if value not in allowed:
                raise TpilError(
                    f"--{name.replace('_', '-')} must be one of {', '.join(allowed)}, got {value!r}"
                )
            object.__setattr__(cfg, name, value)
    if "orca" not in kinds:
        return
    tau = ORCA_TAU if cfg.tau is None else cfg.tau
    try:
        tau = float(tau)
    except (TypeError, ValueError):
        tau = float("nan")
    if not (math.isfinite(tau) and tau > 0):
        raise TpilError(f"--tau must be a number above 0 (the orca reward's temperature), got {cfg.tau!r}")
    object.__setattr__(cfg, "tau", tau)


# the reward's settings, the same fields in every config that builds a reward (ImitateConfig,
# RewardCheckConfig): copied between them as one spec (:func:`reward_settings`), never field by field
REWARD_FIELDS = ("reward", "xi_r", "xi_quantile", "window", "gate", "advance", "off_gate", "tau", "pace")


def reward_settings(cfg: Any) -> dict[str, Any]:
    """The reward's spec of a config (:data:`REWARD_FIELDS`), to build another config's from."""
    return {name: getattr(cfg, name) for name in REWARD_FIELDS}


def reward_options(cfg: Any) -> dict[str, Any]:
    """The keyword arguments of :func:`tpil.rl.rewards.make_reward` a resolved config gives (the window,
    the ordered reward's rules, orca's temperature, ot's pace), for every place that builds a reward from
    one."""
    opts: dict[str, Any] = {"window": int(cfg.window)}
    for name in (*ORDERED_RULES, "tau", "pace"):
        if getattr(cfg, name, None) is not None:
            opts[name] = getattr(cfg, name)
    return opts


AUTO_GATE = (0.2, 0.5, 0.8)  # --xi-quantile auto: the gates tried in turn (docs/imitation.md, "The gate")
GATES = ("global", "per-frame")  # --gate of the ordered reward (docs/imitation.md, "The gate")


def check_quantile(q: object, auto: bool = False) -> float | str:
    """``--xi-quantile``: a number in [0, 1] (or, where ``auto``, the word auto)."""
    if auto and isinstance(q, str) and q.strip().lower() == "auto":
        return "auto"
    try:
        value = float(q)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        value = float("nan")
    if not 0.0 <= value <= 1.0:
        words = "a number in [0, 1] or auto" if auto else "a number in [0, 1]"
        raise TpilError(f"--xi-quantile must be {words}, got {q!r}")
    return value


def check_gate_fields(window: int, gate: str, xi_r: float | None) -> None:
    """``--window``, ``--gate`` and ``--xi-r``, shared by imitate and reward-check."""
    if window < 1:
        raise TpilError(
            f"--window must be at least 1 (demonstration frames a step may advance), got {window}"
        )
    if gate not in GATES:
        raise TpilError(f"--gate must be one of {', '.join(GATES)}, got {gate!r}")
    if xi_r is not None and not (math.isfinite(xi_r) and -1.0 <= xi_r <= 1.0):
        raise TpilError(f"--xi-r must be a cosine in [-1, 1], got {xi_r}")
