"""The config of ``tpil reward-check``: the reward of a representation and one demonstration, measured on
expert, noisy and random rollouts before any RL. Light on imports, like :mod:`tpil.rl.config`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from tpil.errors import TpilError
from tpil.models.registry import resolve_device
from tpil.rl.config import check_demo_view, check_gamma
from tpil.rl.presets import PRESETS
from tpil.rl.registry import (
    LEARNED_REWARDS,
    ORDERED_WINDOW,
    check_gate_fields,
    resolve_reward_options,
    reward_help,
)


@dataclass(frozen=True)
class RewardCheckConfig:
    """:param run: trained representation run directory.
    :param demo: ``tpv`` (third-person demonstration) or ``fpv``.
    :param demo_traj: test-split trajectory used as the demonstration (default: the first).
    :param demo_view: TPV view of the demonstration: a camera index, or ``all`` (codes averaged over cameras).
    :param reward: one learned reward (``paper``, ``cosine``, ``progress``, ``ordered``, ``orca``, ``ot``,
        ``temporal-ot``, ``goal``) or ``all`` of them.
    :param data: dataset to take the demonstration from (default: the run's; must be of the run's env).
    :param episodes: episodes per behaviour.
    :param seed: seed of the first episode; the rollouts use seeds seed, seed + 1, ... (the datasets use
        0..29, so the default 10000 gives new object positions and layouts).
    :param xi_r: threshold of the ``paper`` reward (default: calibrated as ``tpil imitate`` does).
    :param xi_quantile: the calibration's quantile.
    :param window: the ``ordered`` reward's window (demonstration frames its pointer may advance a step).
    :param gate: the ``ordered`` reward's gate: ``global`` or ``per-frame``.
    :param advance: the ``ordered`` reward's rule for a gated step: ``nearest`` or ``furthest`` (default:
        ``tpil imitate``'s default preset's).
    :param off_gate: the ``ordered`` reward's pay off the gate: ``penalty`` (-1) or ``hold`` (default: as
        ``tpil imitate``'s default preset).
    :param tau: the ``orca`` reward's temperature (default 1, ORCA's).
    :param pace: the ``ot`` and ``temporal-ot`` rewards' pace for an episode longer than the demonstration:
        ``stretch`` (the default) or ``hold``.
    :param episode_length: steps per episode (default: the env's).
    :param terminate_on_success: end episodes on success, and pay the terminal step as if the agent stayed
        there (as ``tpil imitate`` does by default): the returns are those PPO would see.
    :param gamma: the discount of that absorbing payment (default: ``tpil imitate``'s for the env).
    :param action_repeat: K > 1: score the frames an agent acting every K env steps sees, as ``tpil imitate
        --action-repeat K`` does: the demonstration's and the held-out experts' every K-th frame, and each
        rollout's (the expert still acts every step; a random action is held for K steps). Default: the
        env's, as ``tpil imitate``'s.
    :param out: output directory for ``reward_check.json`` and the plot (default ``RUN/reward-check-DEMO``).
    :param device: where the encoders run: auto (CUDA when torch sees a GPU), cpu or cuda.
    :param overwrite: replace an output written by tpil (never an input).
    """

    HELP_GROUPS: ClassVar[dict[str, tuple[str, ...]]] = {
        "demonstration": ("demo", "demo_traj", "demo_view", "data"),
        "reward (the same settings as tpil imitate's)": (
            "reward", "xi_r", "xi_quantile", "window", "gate", "advance", "off_gate", "tau",
            "pace",
        ),
        "episodes": ("episodes", "seed", "episode_length", "terminate_on_success", "gamma", "action_repeat"),
        "run": ("out", "device", "overwrite"),
    }  # fmt: skip

    run: str
    demo: str = "tpv"
    demo_traj: str | None = None
    demo_view: str = "0"
    reward: str = field(default="all", metadata={"help": reward_help(None, True) + " Or all of them"})
    data: str | None = None
    episodes: int = 10
    seed: int = 10_000
    xi_r: float | None = None
    xi_quantile: float = 0.2
    window: int = ORDERED_WINDOW
    gate: str = "global"
    advance: str | None = None
    off_gate: str | None = None
    tau: float | None = None
    pace: str | None = None
    episode_length: int | None = None
    terminate_on_success: bool = True
    gamma: float | None = None
    action_repeat: int | None = None
    out: str | None = None
    device: str = "auto"
    overwrite: bool = False

    def __post_init__(self) -> None:
        resolve_device(self.device)  # an unknown device, or cuda without a GPU, is refused here
        if self.demo not in ("tpv", "fpv"):
            raise TpilError(f"--demo must be tpv or fpv, got {self.demo!r}")
        if self.reward not in (*LEARNED_REWARDS, "all"):
            raise TpilError(
                f"--reward must be one of {', '.join(LEARNED_REWARDS)} or all, got {self.reward!r}"
            )
        if self.episodes < 2:
            raise TpilError(f"--episodes must be at least 2, got {self.episodes}")
        if self.seed < 0:
            raise TpilError(f"--seed must be 0 or more, got {self.seed}")
        object.__setattr__(self, "demo_view", check_demo_view(self.demo_view))
        if not 0.0 <= self.xi_quantile <= 1.0:
            raise TpilError(f"--xi-quantile must be in [0, 1], got {self.xi_quantile}")
        check_gate_fields(self.window, self.gate, self.xi_r)
        resolve_reward_options(self, self.kinds, PRESETS["default"])
        check_gamma(self.gamma)
        if self.episode_length is not None and self.episode_length < 1:
            raise TpilError(f"--episode-length must be at least 1, got {self.episode_length}")
        if self.action_repeat is not None and self.action_repeat < 1:
            raise TpilError(f"--action-repeat must be at least 1, got {self.action_repeat}")

    @property
    def kinds(self) -> tuple[str, ...]:
        return LEARNED_REWARDS if self.reward == "all" else (self.reward,)
