"""``tpil reproduce``: one table, ``--table demos``, or ``--all``; its markdown and its JSON."""

from __future__ import annotations

from pathlib import Path

from tpil.reproduce.command import ReproduceConfig
from tpil.reproduce.demos import pending, planned, reproduce_demos
from tpil.reproduce.imitation import reproduce_imitation
from tpil.reproduce.markdown import format_demos_table, format_imitation_table, format_markdown
from tpil.reproduce.plan import reproduce_all, show_stage
from tpil.reproduce.representation import reproduce
from tpil.viz.reward import plot_fig5


def run_reproduce(cfg: ReproduceConfig) -> None:
    """``tpil reproduce``: one table (or ``--all``), its markdown, its JSON."""
    cfg.overrides()  # an out-of-range --set is refused before any work
    _ = cfg.unseen  # so is a missing --unseen-data (Table 1)
    if cfg.all:
        done = reproduce_all(cfg)
        if cfg.plan:
            return
        print(f"{done['rows']} rows ({done['ran']} run now) in {done['wall_seconds'] / 60:.0f} min; reports: "
              + ", ".join(done["reports"].values()))  # fmt: skip
        return
    if cfg.table == "demos":
        _reproduce_demos(cfg)
        return
    if cfg.plan:
        show_stage(f"table {cfg.table}", cfg)
        return
    if cfg.table in ("1", "2"):
        summary = reproduce(cfg)
        print(format_markdown(summary))
        print(f"{cfg.out_dir}/table{cfg.table}.json written ({summary['wall_seconds']:.0f} s)")
        return
    s3 = reproduce_imitation(cfg)
    print(format_imitation_table(s3))
    if cfg.table == "fig5":
        print(f"wrote {plot_fig5(s3, Path(cfg.out_dir) / 'fig5.png')}")
    print(f"{cfg.out_dir}/{'fig5' if cfg.table == 'fig5' else 'table' + cfg.table}.json written")


def _reproduce_demos(cfg: ReproduceConfig) -> None:
    if cfg.plan:
        todo, n = pending(cfg), planned(cfg)
        print(f"table demos: {n - len(todo)} of {n} recorded; {len(todo)} to run")
        return
    print(format_demos_table(reproduce_demos(cfg)))
    print(f"{cfg.out_dir}/demos{cfg.recipe_tag}.json written")
