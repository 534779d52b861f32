"""What ends an imitation run and which of its policies is kept, in one place.

A run ends at ``--steps``; earlier at an evaluation whose learned return passes the exploit bound
(``--stop-on-exploit``, :func:`exploit_bound`), or after ``--stop-on-plateau`` K evaluations without a gain
(:class:`Plateau`). ``--xi-quantile auto`` abandons a gate whose run passes the bound and starts again at
the next stricter one (:func:`gate_attempts`; the last runs its whole budget). Every evaluation is kept
where it is the best so far of its selection (``best``: true success, an oracle; ``learned-return``: the
learned reward's return, none), and the final one as ``last``; ``--select`` names the one saved
(:func:`selected`). The reward check's returns set the scales: no oracle is needed to stop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from tpil.rl.registry import AUTO_GATE

PLATEAU_SHARE = 0.02  # of the expert-to-random gap: the ordered sweep's runs gain 0.1-0.5 an evaluation
# how far above what doing the demonstration earns a policy's learned return may go, in shares of the reward
# check's expert-to-random gap: on the two tuning datasets the policies that did the task stayed within
# 0.24 of it and the exploits of the progress sweep went 0.38-0.86 past it (BENCHMARKS.md, "The exploit flag")
EXPLOIT_MARGIN = 0.3
EXPLOIT_MARGIN_EXPERT = 0.5  # a check without the demonstration's own return: half the gap past the expert


# a calibrated gate below this passes nearly every frame: every run measured at one was exploited (Panda's
# held-out traj_0002 at 0.31; the block world at 0.04, and at 0.32 with --xi-quantile 0.5; Fig. 5's 0.44 and
# 0.47), none of the runs that imitated had one (0.51-0.85; BENCHMARKS.md, "Imitation from demonstrations
# nobody tuned on", "Fig. 5" and the block world's Table III under the default reward)
LOOSE_GATE = 0.5


def loose_gate_warning(reward: str, xi_r: float | None) -> str | None:
    """One warning line when the gated frame rewards' (``ordered``, ``progress``) calibrated gate is below
    :data:`LOOSE_GATE`, else None."""
    if reward not in ("ordered", "progress") or xi_r is None or xi_r >= LOOSE_GATE:
        return None
    return (
        f"warning: the gate xi_r {xi_r:.3f} is below {LOOSE_GATE}: nearly every frame passes it, and every "
        f"run measured at such a gate found frames the {reward} reward overpays; try a stricter "
        "--xi-quantile or another --demo-traj, and read the run's learned return against the check's expert"
    )


def exploit_bound(check: dict[str, Any] | None) -> float | None:
    """The learned return past which a policy is suspected of exploiting the reward: what doing the task
    earns (the better of the reward check's expert and the demonstration's own first-person frames,
    ``learned_return["demonstration"]``) plus :data:`EXPLOIT_MARGIN` of the expert-to-random gap. A check
    recorded before the demonstration's return was (no ``demonstration``): the expert's return plus
    :data:`EXPLOIT_MARGIN_EXPERT` of the gap. None without a check."""
    if check is None:
        return None
    lr = check["learned_return"]
    expert, random, demo = float(lr["expert"]), float(lr["random"]), lr.get("demonstration")
    gap = abs(expert - random)
    if demo is None:
        return expert + EXPLOIT_MARGIN_EXPERT * gap
    return max(expert, float(demo)) + EXPLOIT_MARGIN * gap


def reward_exploit(check: dict[str, Any] | None, policy_return: float) -> dict[str, Any] | None:
    """Whether PPO's policy scored far above what doing the task earns on its own learned reward
    (``policy_return``: the best evaluation's learned return): past :func:`exploit_bound`. A policy that
    beats the demonstration itself at looking like the demonstration has most likely found frames the
    reward overpays (docs/history.md, "Imitation from any demonstration"): no oracle is needed to see it."""
    bound = exploit_bound(check)
    if check is None or bound is None:
        return None
    lr = check["learned_return"]
    return {"policy_return": policy_return, "expert_return": lr["expert"],
            "demonstration_return": lr.get("demonstration"), "bound": bound,
            "suspected": bool(policy_return > bound)}  # fmt: skip


def plateau_delta(check: dict[str, Any] | None) -> float:
    """The gain in learned return that counts for ``--stop-on-plateau``: :data:`PLATEAU_SHARE` of the
    reward check's expert-to-random gap (the reward's own scale), or any gain without a check."""
    if not check:
        return 0.0
    lr = check["learned_return"]
    return PLATEAU_SHARE * max(float(lr["expert"]) - float(lr["random"]), 0.0)


class Plateau:
    """``--stop-on-plateau K``: true once ``K`` evaluations in a row have not raised the learned return by
    more than ``delta`` above the last one that did (the first evaluation sets it)."""

    def __init__(self, patience: int, delta: float) -> None:
        self.patience, self.delta = int(patience), float(delta)
        self.anchor: float | None = None
        self.since = 0

    def update(self, learned_return: float) -> bool:
        if self.anchor is None or learned_return > self.anchor + self.delta:
            self.anchor, self.since = float(learned_return), 0
        else:
            self.since += 1
        return self.since >= self.patience


def gate_attempts(xi_quantile: float | str) -> tuple[float, ...]:
    """The gates a run tries in turn: ``auto``'s :data:`~tpil.rl.registry.AUTO_GATE`, or the one given."""
    return AUTO_GATE if xi_quantile == "auto" else (float(xi_quantile),)


@dataclass
class Stops:
    """The early stops of one attempt: ``stop_above`` (the exploit bound, or None: never) and ``plateau``
    (``--stop-on-plateau``'s K evaluations and the gain that counts; 0: never). ``abandon``: a run stopped
    at the bound is given up, with no final evaluation and no policy (an auto gate that is not the last)."""

    stop_above: float | None = None
    patience: int = 0
    delta: float = 0.0
    abandon: bool = False

    @classmethod
    def of(cls, cfg: Any, check: dict[str, Any] | None, last_try: bool) -> Stops:
        """The stops of an attempt of ``cfg`` after its reward check ``check``."""
        bound = exploit_bound(check) if cfg.stop_on_exploit or not last_try else None
        return cls(bound, int(cfg.stop_on_plateau), plateau_delta(check), abandon=not last_try)

    def __post_init__(self) -> None:
        self._plateau = Plateau(self.patience, self.delta) if self.patience else None

    def at_evaluation(self, step: int, learned_return: float) -> dict[str, Any] | None:
        """Whether the evaluation at ``step`` ends the run: the record of why (``reason`` exploit or
        plateau), or None."""
        at = {"step": int(step), "learned_return": float(learned_return)}
        if self.stop_above is not None and learned_return > self.stop_above:
            return {"reason": "exploit", **at, "bound": self.stop_above}
        if self._plateau is not None and self._plateau.update(learned_return):
            pl = self._plateau
            return {"reason": "plateau", **at, "best_learned_return": pl.anchor, "evaluations": pl.patience,
                    "min_delta": pl.delta}  # fmt: skip
        return None

    def abandons(self, stopped: dict[str, Any] | None) -> bool:
        """Whether a run that ended so is given up (the auto gate starts again)."""
        return self.abandon and stopped is not None and stopped["reason"] == "exploit"


def selected(selections: dict[str, dict[str, Any]], select: str) -> dict[str, Any]:
    """The result's top-level fields from ``--select``'s final evaluation: its success and returns,
    ``select`` (which selection) and ``selected_step`` (the evaluation it comes from)."""
    chosen = selections[select]
    fields = {k: v for k, v in chosen.items() if k != "step"}
    return {**fields, "select": select, "selected_step": chosen["step"]}


def stopped_line(s: dict[str, Any], steps: int) -> str:
    """The one line that says a run stopped early, and why."""
    if s["reason"] == "plateau":
        return (f"stopped at step {s['step']} of {steps} (--stop-on-plateau {s['evaluations']}): the learned "
                f"return has not passed {s['best_learned_return']:.1f} + {s['min_delta']:.2f} in "
                f"{s['evaluations']} evaluations")  # fmt: skip
    return (
        f"stopped at step {s['step']} of {steps} (--stop-on-exploit): the learned return "
        f"{s['learned_return']:.1f} passed the exploit bound {s['bound']:.1f}"
    )


def selected_step(result: dict[str, Any]) -> int:
    """The step of a result's kept policy (``best_step`` in results written before ``selected_step``)."""
    return int(result.get("selected_step", result.get("best_step", 0)))
