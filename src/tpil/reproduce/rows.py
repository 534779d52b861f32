"""The paper's numbers and every reproduction table's rows, declared once: Tables I and II (the
representations), Table III and the ladder (imitation), and the demonstration sweep."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from tpil.envs import ENV_IDS
from tpil.rl.config import PRESETS, env_obs

PAPER_TABLE1 = {  # alignment error, (Minecraft, Panda)
    "multi-view TCN": (0.2725, 0.2861),
    "ours 0-d v": (0.2606, 0.2036),
    "ours 4-d v": (0.2398, 0.1892),
    "ours 8-d v": (0.2329, 0.1550),
    "ours 12-d v": (0.2571, 0.1999),
}


PAPER_TABLE2 = {  # Panda, 8-d v
    "L_tc + L_permute + L_recon": 0.1550,
    "L_tc + L_vmatch + L_recon": 0.2518,
    "L_tc + L_recon": 0.1922,
    "L_tc + L_permute": 0.1748,
    "L_tc": 0.1844,
    "5 L_tc + L_permute + L_recon": 0.1695,
    "L_tc + 5 L_permute + L_recon": 0.1616,
}


PAPER_TABLE3 = {  # (success, reward mean, reward std): Minecraft, Panda
    "random policy": ((0.0, 10.3, 9.47), (0.0, 48.4, 11.0)),
    "single-view TCN (first-person)": ((0.12, 12.6, 8.33), (0.16, 64.0, 8.42)),
    "ours (first-person)": ((0.46, 19.8, 9.34), (0.36, 69.3, 8.45)),
    "multi-view TCN (third-person)": ((0.31, 18.9, 12.4), (0.32, 66.4, 9.00)),
    "ours (third-person)": ((0.52, 21.9, 10.5), (0.44, 71.2, 7.01)),
}


# row name -> (the run directory it makes under out/table<N>/, minus "-s<seed>"; its TrainConfig fields)
TABLE1_ROWS: dict[str, tuple[str, dict[str, Any]]] = {
    "multi-view TCN": ("multiview_TCN", {"model": "tcn-multi", "v_dim": 0}),
    "ours 0-d v": ("ours_0d_v", {"model": "dual-ae", "v_dim": 0}),
    "ours 4-d v": ("ours_4d_v", {"model": "dual-ae", "v_dim": 4}),
    "ours 8-d v": ("ours_8d_v", {"model": "dual-ae", "v_dim": 8}),
    "ours 12-d v": ("ours_12d_v", {"model": "dual-ae", "v_dim": 12}),
}


TABLE2_ROWS: dict[str, tuple[str, dict[str, Any]]] = {
    "L_tc + L_permute + L_recon": ("L_tc_p_L_permute_p_L_recon", {}),
    "L_tc + L_vmatch + L_recon": ("L_tc_p_L_vmatch_p_L_recon", {"permute": "vmatch"}),
    "L_tc + L_recon": ("L_tc_p_L_recon", {"permute": "none"}),
    "L_tc + L_permute": ("L_tc_p_L_permute", {"recon": False}),
    "L_tc": ("L_tc", {"permute": "none", "recon": False}),
    "5 L_tc + L_permute + L_recon": ("5_L_tc_p_L_permute_p_L_recon", {"alpha": 5.0}),
    "L_tc + 5 L_permute + L_recon": ("L_tc_p_5_L_permute_p_L_recon", {"beta": 5.0}),
}


BUDGETS = {"quick": 300, "paper": 1500}


TABLES = ("1", "2", "3", "ladder", "fig5", "demos")


ENVS = ("panda", "blockworld")


# representation name -> (model, v_dim)
REPRESENTATIONS = {"ours": ("dual-ae", 8), "tcn-multi": ("tcn-multi", 0), "tcn-single": ("tcn-single", 0)}


@dataclass(frozen=True)
class Row:
    """One row: ``rep`` None is the random policy; ``obs``/``reward``/``policy_width`` as in imitate."""

    name: str
    slug: str
    rep: str | None
    demo: str = "tpv"
    reward: str = "paper"
    obs: str | None = "h"  # None: the env's default (tpil imitate's)
    policy_width: int = 0
    same_as: str = ""  # a ladder row with the identical settings: its runs are this row's results
    demo_traj: str | None = None  # the demonstration (default: the test split's first)


def ladder_rows() -> list[Row]:
    return [
        Row(
            "(a) privileged state, 64-64 MLP",
            "a-state-w64",
            "ours",
            reward="env",
            obs="state",
            policy_width=64,
        ),
        Row("(b) ours' h, paper MLP (16-16)", "b-ours-h-w16", "ours", reward="env"),
        Row("(b) ours' h, 64-64 MLP", "b-ours-h-w64", "ours", reward="env", policy_width=64),
        Row("(c) multi-view TCN's h, paper MLP (16-16)", "c-tcn-h-w16", "tcn-multi", reward="env"),
        Row("(c) multi-view TCN's h, 64-64 MLP", "c-tcn-h-w64", "tcn-multi", reward="env", policy_width=64),
    ]


def default_obs(env: str) -> str:
    """The observation ``tpil imitate`` gives ``env``'s policy by default: Table III's best-reward rows'."""
    return env_obs(ENV_IDS.get(env, ""))


# what a best-reward row's slug adds for an observation other than the paper's h (the env's default)
OBS_SLUG = {"h": "", "h+proprio": "-hp"}


def table3_rows(best_reward: str, policy_width: int, obs: str = "h") -> list[Row]:
    """Table III's rows; with a policy width other than the paper's, every row says so in its name and
    slug (so the paper-policy rows and the wider ones never share a result); the best-reward rows see
    ``obs`` (the env's default observation), named where it is not the paper's ``h``."""
    w, seen = policy_width, "" if obs == "h" else f", {obs}"
    b = f"{best_reward}{OBS_SLUG[obs]}"
    rows = [
        Row("random policy", "random", None),
        Row("single-view TCN (first-person)", "tcn-single-fpv", "tcn-single", "fpv", policy_width=w),
        Row("ours (first-person)", "ours-fpv", "ours", "fpv", policy_width=w),
        Row("multi-view TCN (third-person)", "tcn-multi-tpv", "tcn-multi", "tpv", policy_width=w),
        Row("ours (third-person)", "ours-tpv", "ours", "tpv", policy_width=w),
        Row("ceiling: env's dense reward, ours' h", "ceiling-ours", "ours", reward="env", policy_width=w,
            same_as=f"b-ours-h-w{w or 16}"),
        Row(f"single-view TCN (first-person), {best_reward} reward{seen}", f"tcn-single-fpv-{b}",
            "tcn-single", "fpv", best_reward, obs, policy_width=w),
        Row(f"ours (first-person), {best_reward} reward{seen}", f"ours-fpv-{b}", "ours", "fpv",
            best_reward, obs, policy_width=w),
        Row(f"multi-view TCN (third-person), {best_reward} reward{seen}", f"tcn-multi-tpv-{b}",
            "tcn-multi", "tpv", best_reward, obs, policy_width=w),
        Row(f"ours (third-person), {best_reward} reward{seen}", f"ours-tpv-{b}", "ours", "tpv",
            best_reward, obs, policy_width=w),
    ]  # fmt: skip
    if not w:
        return rows
    return [
        r if r.rep is None else replace(r, name=f"{r.name}, {w}-{w} policy", slug=f"{r.slug}-w{w}")
        for r in rows
    ]


PAPER_ROWS = ("random", "tcn-single-fpv", "ours-fpv", "tcn-multi-tpv", "ours-tpv")


# the default preset's reward and width (its ordered rules are resolved by ImitateConfig from the preset)
RECIPE: dict[str, Any] = {k: PRESETS["default"][k] for k in ("reward", "policy_width")}


DEMO_ROWS = [  # obs None: the env's own (tpil imitate's default)
    Row("ours (third-person)", "ours-tpv", "ours", "tpv", obs=None, **RECIPE),
    Row("multi-view TCN (third-person)", "tcn-multi-tpv", "tcn-multi", "tpv", obs=None, **RECIPE),
    Row("ours (first-person)", "ours-fpv", "ours", "fpv", obs=None, **RECIPE),
    Row("single-view TCN (first-person)", "tcn-single-fpv", "tcn-single", "fpv", obs=None, **RECIPE),
]


PAIRS = {"ours-tpv": "tcn-multi-tpv", "ours-fpv": "tcn-single-fpv"}  # ours -> the TCN it is compared with
