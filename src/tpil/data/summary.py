"""``tpil info``: a dataset's summary, and its table form that every command writing a dataset prints."""

from __future__ import annotations

import json
from dataclasses import dataclass

from tpil.data.dataset import open_dataset


@dataclass(frozen=True)
class InfoConfig:
    """:param file: dataset to summarise. :param json: print the summary as JSON."""

    file: str
    json: bool = False


def format_summary(s: dict[str, object]) -> str:
    views = s["views"]
    assert isinstance(views, dict)
    split = s["split"]
    assert isinstance(split, dict)
    lengths = s["trajectory_length"]
    assert isinstance(lengths, dict)
    rows = [
        ("file", s["path"]),
        ("env", s["env_id"]),
        ("trajectories", s["trajectories"]),
        ("views", f"1 FPV + {views['tpv']} TPV"),
        ("frames per view", s["frames_per_view"]),
        ("frames, all views", s["frames_total"]),
        ("trajectory length", f"{lengths['min']}..{lengths['max']}"),
        ("split", f"{split['train']} train / {split['test']} test"),
        ("expert success", f"{float(s['success_rate']):.1%}"),  # type: ignore[arg-type]
        ("image size", f"{s['image_size']}x{s['image_size']}"),
        ("fps", s["fps"]),
        ("created by", s["created_by"]),
    ]
    w = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{w}}  {v}" for k, v in rows)


def run_info(cfg: InfoConfig) -> None:
    with open_dataset(cfg.file) as ds:
        s = ds.summary()
    print(json.dumps(s, indent=2) if cfg.json else format_summary(s))
