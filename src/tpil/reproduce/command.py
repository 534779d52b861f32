"""``tpil reproduce``'s one config: which table, on which data, at which budgets. Every table module
(:mod:`~tpil.reproduce.representation`, :mod:`~tpil.reproduce.imitation`, :mod:`~tpil.reproduce.demos`,
:mod:`~tpil.reproduce.plan`) takes it and reads the resolved settings through its properties."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tpil.cliconfig import parse_override
from tpil.errors import TpilError
from tpil.reproduce.ledger import parse_shard
from tpil.reproduce.rows import (
    BUDGETS,
    DEMO_ROWS,
    ENVS,
    TABLE1_ROWS,
    TABLE2_ROWS,
    TABLES,
)
from tpil.rl.config import PRESETS, VEC_ENVS
from tpil.train import TrainConfig

VECS = VEC_ENVS
# ImitateConfig fields the demos table sets itself: --imitate-set refuses them (value: the flag to use)
OWN_IMITATE_FIELDS = {"run": "", "demo": "", "demo_traj": "", "out": "", "seed": "", "overwrite": "",
                      "quiet": "", "steps": "ppo-steps", "n_envs": "n-envs", "vec": "vec",
                      "eval_every": "eval-every", "eval_episodes": "eval-episodes",
                      "final_episodes": "final-episodes", "check_episodes": "check-episodes"}  # fmt: skip


@dataclass(frozen=True)
class ReproduceConfig:
    """``tpil reproduce``: one paper table, every row, its JSON and markdown.

    :param table: 1 (alignment vs v_dim and TCN), 2 (loss ablations), 3 (imitation), ladder (PPO on the
        env's true reward), fig5 (success vs training trajectories), demos (imitation from many
        demonstrations, one PPO seed each, the default recipe).
    :param env: panda or blockworld (the paper's Minecraft column).
    :param data: dataset (default data/ENV.h5).
    :param out: runs and JSON (default results/, results/blockworld/ for the block world).
    :param budget: quick (300 steps) or paper (1500 steps, the default) per representation.
    :param steps: representation training steps per row (overrides budget).
    :param imitation_steps: training steps of the representations the imitation tables use (Table 3,
        ladder, fig5; default: --steps or the budget's). With --all, Tables 1 and 2 and the imitation tables
        may want different budgets.
    :param seeds: seeds per row, comma-separated.
    :param jobs: Tables 1 and 2: rows trained at once.
    :param ppo_steps: Table 3, ladder, fig5: PPO steps (default: the paper's, 100000 on panda, 50000 on
        blockworld).
    :param best_reward: Table 3's non-paper reward rows (default: tpil imitate's default reward).
    :param policy_width: Table 3, fig5: policy width (0: the paper's, two layers of the input's width).
    :param fig5_reward: fig5's reward (default: tpil imitate's default reward; ``paper`` for the paper's
        figure's own).
    :param rows: Tables 1, 2, 3, ladder, demos: only these row slugs, comma-separated (all when empty;
        Table 1's: multiview_TCN, ours_0d_v, ours_4d_v, ours_8d_v, ours_12d_v).
    :param unseen_data: Table 1: a dataset of cameras the training rig does not have (``tpil collect panda
        --rig unseen``); every row is also evaluated on all its trajectories, and the linear probes and
        permutation reconstructions are added as columns. Default: ENV-unseen.h5 beside the dataset, when it
        exists.
    :param force: rerun rows whose result exists.
    :param plan: print, per table, how many (row, seed)s are recorded and which would run; run nothing.
    :param all: everything: collect what is missing, Tables I, II and III, Fig. 5, the figures and the
        report (resumable; env may be both).
    :param fig5_data: Fig. 5's dataset (Panda, 50 trajectories, 10 for test; collected when missing).
    :param fig5_trajectories: Fig. 5's training-trajectory counts.
    :param fig5_demos: Fig. 5's demonstrations per count: the first of the test split, one PPO seed each
        (the first of ``--seeds``).
    :param demo_data: demos: more datasets whose test trajectories are demonstrations too (each with its
        own representations), comma-separated.
    :param demos: demos: test trajectories per dataset.
    :param shard: i/n: run only every n-th (row, seed) still to run, so that n processes (a job array)
        share one table; they may write into one results folder at once (the ledger merges their records).
    :param set: a tpil train field for every row's representation, KEY=VALUE (repeatable).
    :param imitate_set: demos: a tpil imitate field for every run, KEY=VALUE (repeatable), for example
        algo=sac or policy_width=256; the runs go to their own folder (demos-KEY=VALUE,...), so recipes
        never mix in one table.
    :param n_envs: PPO's parallel envs per imitation row. :param eval_episodes: episodes per evaluation
        during PPO. :param final_episodes: episodes of each row's final evaluation.
    :param check_episodes: Table 3, ladder, fig5, demos: episodes per behaviour of each run's reward check
        before PPO (0: none; the exploit flag needs it).
    :param eval_every: Table 3, ladder, fig5, demos: PPO env steps between evaluations.
    :param vec: Table 3, ladder, fig5, demos: PPO's vector envs, grouped (a process a core, several envs
        each, encoded there; the default), subproc (one process each) or dummy (in this process)."""

    table: str = ""
    env: str = "panda"
    data: str | None = None
    out: str | None = None
    budget: str = "paper"
    steps: int | None = None
    imitation_steps: int | None = None
    seeds: tuple[int, ...] = (0, 1, 2)
    jobs: int = 2
    ppo_steps: int | None = None
    best_reward: str = str(PRESETS["default"]["reward"])
    policy_width: int = 0
    fig5_reward: str = str(PRESETS["default"]["reward"])
    rows: tuple[str, ...] = ()
    unseen_data: str | None = None
    force: bool = False
    plan: bool = False
    all: bool = False
    fig5_data: str = "data/panda-fig5.h5"
    fig5_trajectories: tuple[int, ...] = (8, 16, 24, 40)
    fig5_demos: int = 3
    demo_data: tuple[str, ...] = ()
    demos: int = 5
    shard: str = ""
    set: tuple[str, ...] = field(default=(), metadata={"append": True, "metavar": "KEY=VALUE"})
    imitate_set: tuple[str, ...] = field(default=(), metadata={"append": True, "metavar": "KEY=VALUE"})
    n_envs: int = 8
    eval_episodes: int = 40
    final_episodes: int = 100
    check_episodes: int = 6
    eval_every: int = 10_000
    vec: str = "grouped"

    def __post_init__(self) -> None:
        if self.all:
            if self.table:
                raise TpilError("--all runs every table; drop --table")
            if self.env not in (*ENVS, "both"):
                raise TpilError(f"--env must be one of {', '.join(ENVS)} or both, got {self.env!r}")
            return self._check_numbers()
        if not self.table:
            raise TpilError(f"--table: give one of {', '.join(TABLES)}, or --all for everything")
        if self.table not in TABLES:
            raise TpilError(f"--table must be one of {', '.join(TABLES)}, got {self.table!r}")
        if self.env not in ENVS:
            _check_outside_env(self.env, self.table)
        self._check_numbers()
        unknown = sorted(set(self.rows) - {r.slug for r in DEMO_ROWS})
        slugs = [slug for slug, _ in (TABLE1_ROWS if self.table == "1" else TABLE2_ROWS).values()]
        if self.table in ("1", "2") and set(self.rows) - set(slugs):
            bad = sorted(set(self.rows) - set(slugs))
            raise TpilError(f"--rows: unknown {bad}; Table {self.table}'s rows are {', '.join(slugs)}")
        self.imitate_overrides()
        if self.table == "demos" and unknown:
            raise TpilError(f"--rows: unknown {unknown}; this table's rows are {[r.slug for r in DEMO_ROWS]}")

    def _check_numbers(self) -> None:
        if self.budget not in BUDGETS:
            raise TpilError(f"--budget must be one of {', '.join(BUDGETS)}, got {self.budget!r}")
        for name in ("steps", "imitation_steps", "ppo_steps"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise TpilError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")
        if not self.seeds or any(s < 0 for s in self.seeds):
            raise TpilError(
                f"--seeds: expected comma-separated integers >= 0 such as 0,1,2, got {self.seeds}"
            )
        if self.fig5_demos < 1:
            raise TpilError(f"--fig5-demos must be at least 1 (demonstrations a count), got "
                            f"{self.fig5_demos}")  # fmt: skip
        if not self.fig5_trajectories or min(self.fig5_trajectories) < 1:
            raise TpilError(f"--fig5-trajectories: counts must be at least 1, got {self.fig5_trajectories}")
        for name in ("n_envs", "eval_episodes", "final_episodes", "demos", "eval_every"):
            if getattr(self, name) < 1:
                raise TpilError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")
        if self.check_episodes < 0 or self.check_episodes == 1:
            raise TpilError(f"--check-episodes must be 0 (no check) or at least 2, got {self.check_episodes}")
        if self.vec not in VECS:
            raise TpilError(f"--vec must be one of {', '.join(VECS)}, got {self.vec!r}")
        parse_shard(self.shard)
        if self.jobs < 1:
            raise TpilError(f"--jobs must be at least 1, got {self.jobs}")
        if self.policy_width < 0:
            raise TpilError(f"--policy-width must be 0 (the paper's) or more, got {self.policy_width}")

    @property
    def data_path(self) -> str:
        return self.data or f"data/{self.env}.h5"

    @property
    def out_dir(self) -> str:
        return self.out or ("results" if self.env == "panda" else f"results/{self.env}")

    @property
    def rep_steps(self) -> int:
        """Tables I and II: training steps per row."""
        return self.steps if self.steps is not None else BUDGETS[self.budget]

    @property
    def imitation_rep_steps(self) -> int:
        """The imitation tables and demos: training steps of their representations."""
        return self.imitation_steps if self.imitation_steps is not None else self.rep_steps

    @property
    def ppo_budget(self) -> int:
        return self.ppo_steps or (50_000 if self.env == "blockworld" else 100_000)

    @property
    def unseen_path(self) -> str:
        """Table I's unseen-camera dataset: the one given (it must exist), else ENV-unseen.h5 beside the
        dataset if it exists, else none (the table then has no unseen column)."""
        if self.unseen_data is not None:
            if not Path(self.unseen_data).is_file():
                how = f"tpil collect {self.env} --rig unseen --test-fraction 0 --out {self.unseen_data}"
                raise TpilError(f"--unseen-data: {self.unseen_data} does not exist; collect it with `{how}`")
            return self.unseen_data
        default = Path(self.data_path).parent / f"{self.env}-unseen.h5"
        return str(default) if default.is_file() else ""

    @property
    def unseen(self) -> str:
        """The unseen-camera dataset this table evaluates on: Table I's :attr:`unseen_path`; "" otherwise."""
        return self.unseen_path if self.table == "1" else ""

    @property
    def datasets(self) -> tuple[str, ...]:
        """demos: the datasets whose test trajectories are the demonstrations, ``--data`` first."""
        return (self.data_path, *self.demo_data)

    @property
    def demos_seed(self) -> int:
        """demos: the PPO seed of every run (the first of ``--seeds``)."""
        return self.seeds[0]

    def imitate_overrides(self) -> tuple[tuple[str, Any], ...]:
        """``--imitate-set``'s (key, value)s, sorted; a field the table sets itself, or out of range, is
        refused here."""
        from tpil.rl.config import ImitateConfig

        pairs = tuple(
            sorted(parse_override(ImitateConfig, item, "--imitate-set") for item in self.imitate_set)
        )
        for key, _ in pairs:
            if key in OWN_IMITATE_FIELDS:
                use = OWN_IMITATE_FIELDS[key]
                raise TpilError(
                    f"--imitate-set: {key} is set by the table itself" + (f" (use --{use})" if use else "")
                )
        if pairs and self.table != "demos":
            raise TpilError("--imitate-set is for --table demos only")
        ImitateConfig(run="-", **dict(pairs))
        return pairs

    @property
    def recipe_tag(self) -> str:
        """``demos``' folder suffix for ``--imitate-set`` (empty for the default recipe)."""
        pairs = self.imitate_overrides()
        return "-" + ",".join(f"{k}={v}" for k, v in pairs) if pairs else ""

    def overrides(self) -> tuple[tuple[str, Any], ...]:
        """``--set``'s (key, value)s, converted like the train flags; out of range is refused here."""
        pairs = tuple(parse_override(TrainConfig, item) for item in self.set)
        TrainConfig(data="-", out="-", **dict(pairs))  # an out-of-range --set is refused before any work
        return pairs


def _check_outside_env(env: str, table: str) -> None:
    """``--env`` beyond tpil's own: an adapted env (``metaworld/reach-v3``, a registered adapter) runs
    the representation tables and the imitation sweep (``--table demos``); the other tables compare
    against the paper's Panda and Minecraft columns."""
    from tpil.envs import resolve

    try:
        resolve(env)
    except ValueError:
        raise TpilError(f"--env must be one of {', '.join(ENVS)} or an adapted env such as "
                        f"metaworld/reach-v3, got {env!r}") from None  # fmt: skip
    if table not in ("1", "2", "demos"):
        raise TpilError(f"--table {table}: on {env} only tables 1, 2 and demos run (the others are the "
                        "paper's Panda and Minecraft columns)")  # fmt: skip
