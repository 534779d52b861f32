"""``tpil reproduce``: one table, ``--table demos``, or ``--all``; its markdown and its JSON."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from tpil.reproduce.command import ReproduceCommand
from tpil.reproduce.demos import pending, reproduce_demos
from tpil.reproduce.imitation import reproduce_imitation
from tpil.reproduce.markdown import format_demos_table, format_imitation_table, format_markdown
from tpil.reproduce.plan import reproduce_all, show_stage
from tpil.reproduce.representation import reproduce
from tpil.viz.reward import plot_fig5


def run_reproduce(cmd: ReproduceCommand) -> None:
    """``tpil reproduce``: one table (or ``--all``), its markdown, its JSON."""
    overrides = cmd.overrides()
    if cmd.all:
        done = reproduce_all(cmd, overrides)
        if cmd.plan:
            return
        print(f"{done['rows']} rows ({done['ran']} run now) in {done['wall_seconds'] / 60:.0f} min; reports: "
              + ", ".join(done["reports"].values()))  # fmt: skip
        return
    if cmd.table in ("1", "2"):
        cfg = cmd.representation_table(overrides)
        if cmd.plan:
            show_stage(f"table {cfg.table}", cfg)
            return
        summary = reproduce(cfg)
        print(format_markdown(summary))
        print(f"{cfg.out}/table{cfg.table}.json written ({summary['wall_seconds']:.0f} s)")
        return
    if cmd.table == "demos":
        _reproduce_demos(cmd, overrides)
        return

    cfg3 = cmd.imitation_table(overrides)
    if cmd.plan:
        show_stage(f"table {cmd.table}", cfg3)
        return
    s3 = reproduce_imitation(cfg3)
    print(format_imitation_table(s3))
    if cmd.table == "fig5":
        print(f"wrote {plot_fig5(s3, Path(cmd.out_dir) / 'fig5.png')}")
    print(f"{cmd.out_dir}/{'fig5' if cmd.table == 'fig5' else 'table' + cmd.table}.json written")


def _reproduce_demos(cmd: ReproduceCommand, overrides: tuple[tuple[str, Any], ...]) -> None:
    cfg = cmd.demos_table(overrides)
    if cmd.plan:
        todo = pending(cfg)
        n = len(cfg.selected()) * cfg.demos * len(cfg.datasets)
        print(f"table demos: {n - len(todo)} of {n} recorded; {len(todo)} to run")
        return
    print(format_demos_table(reproduce_demos(cfg)))
    print(f"{cmd.out_dir}/demos.json written")
