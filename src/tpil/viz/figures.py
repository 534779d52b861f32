"""``tpil figures PATH``: every figure of a training run, an imitation run or a reproduction's results."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tpil import checkpoint as ckpt
from tpil.data.dataset import open_dataset
from tpil.data.samplers import FrameStore
from tpil.errors import TpilError
from tpil.evaluate import run_dataset
from tpil.models import load
from tpil.outputs import Claim, nearest_existing
from tpil.viz.imitation import plot_imitation
from tpil.viz.representation import plot_alignment, plot_permutations, plot_training_curves, plot_tsne
from tpil.viz.reward import plot_fig5


@dataclass(frozen=True)
class FiguresConfig:
    """``tpil figures``.

    :param path: a training run (t-SNE, permutations, alignment, training curves), an imitation run (reward
        along a replayed episode, success over training) or a results folder with fig5.json (Fig. 5).
    :param out: folder for the PNGs (default: PATH/figures).
    :param compare: another training run drawn beside PATH in the t-SNE (e.g. multi-view TCN).
    :param data: dataset for the representation figures (default: the run's own, test split).
    """

    path: str
    out: str | None = None
    compare: str | None = None
    data: str | None = None


def kind_of(path: str | os.PathLike[str]) -> str:
    p = Path(path)
    if (p / "imitate.json").exists():
        return "imitation"
    if (p / "config.json").exists() and (p / "model.safetensors").exists():
        return "run"
    if (p / "fig5.json").exists():
        return "results"
    raise TpilError(
        f"{p}: not a training run (config.json + model.safetensors), an imitation run (imitate.json) or a "
        "results folder with fig5.json; give one of those"
    )


def _writable(out: Path) -> Path:
    """Refuse an ``--out`` that could not be created or written, creating nothing: each figure makes the
    folder when it is saved (:func:`tpil.viz.common.save_figure`), after every input has been read."""
    probe = nearest_existing(out)
    if not probe.is_dir():
        raise TpilError(f"--out: {probe} is a file; give a folder for the figures")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise TpilError(f"--out: cannot write to {probe} (permission denied); choose another folder")
    return out


def run_figures(
    model_run: str, out: Path, compare: str | None = None, data: str | None = None
) -> dict[str, Any]:
    model, config = load(model_run)
    with open_dataset(data or run_dataset(model_run, config)) as ds:
        store = FrameStore.load(ds, "test")
    models = {Path(model_run).name: model}
    if compare:
        models[Path(compare).name] = load(compare)[0]
    facts: dict[str, Any] = {"tsne": plot_tsne(models, store, out / "tsne.png")}
    if getattr(model, "v_dim", 0) > 0:
        facts["permutations"] = plot_permutations(model, store, out / "permutations.png")
    facts["alignment"] = plot_alignment(model, store, out / "alignment.png")
    if (Path(model_run) / "tb").is_dir():
        facts["training_curves"] = plot_training_curves(model_run, out / "training_curves.png")
    return facts


def make_figures(cfg: FiguresConfig) -> dict[str, Any]:
    """Every figure ``cfg.path`` supports, into ``cfg.out``; returns what each drew (tpil.viz modules)."""
    kind = kind_of(cfg.path)
    if cfg.compare is not None and kind_of(cfg.compare) != "run":
        raise TpilError(f"--compare: {cfg.compare} is not a training run")
    out = _writable(Path(cfg.out) if cfg.out else Path(cfg.path) / "figures")
    with Claim(out):  # a second `tpil figures` into the same folder is refused while this one draws
        if kind == "run":
            return run_figures(cfg.path, out, cfg.compare, cfg.data)
        if kind == "imitation":
            return {"imitation": plot_imitation(cfg.path, out / "imitation.png")}
        fig5 = ckpt.read_json(Path(cfg.path) / "fig5.json")
        return {"fig5": {"path": str(plot_fig5(fig5, out / "fig5.png"))}}


def run_figures_command(cfg: FiguresConfig) -> None:
    """``tpil figures``: draw, then list what was drawn."""
    for name, f in make_figures(cfg).items():
        print(f"{name:<16} {f['path']}")
