"""``tpil merge a.h5 b.h5 ... --out all.h5``: join the shards of one collection (``tpil collect --shard
i/n``) into the file a single run would have written: the same trajectories, arrays, attributes and split.
Shards must come from the same env, image size, views and rig; a name in two shards is refused."""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import h5py
import numpy as np

from tpil.data.dataset import DatasetWriter, open_dataset
from tpil.data.summary import format_summary
from tpil.errors import TpilError

MUST_MATCH = ("env_id", "image_size", "fps", "tpv_rig", "rig", "tpv_cameras", "split_seed", "test_fraction")


@dataclass(frozen=True)
class MergeConfig:
    """``tpil merge``. :param files: the shard files. :param out: the merged dataset.
    :param overwrite: replace an existing tpil dataset at out."""

    files: tuple[str, ...]
    out: str
    overwrite: bool = False

    def __post_init__(self) -> None:
        if len(self.files) < 1:
            raise TpilError("files: give the shard files to merge")


RUN_ONLY = ("out", "workers", "overwrite")  # settings of how a shard ran, not of what it recorded


def _config_of(ds: Any) -> dict[str, Any]:
    config = dict(json.loads(ds.attrs.get("config", "{}")))
    return {k: v for k, v in config.items() if k not in RUN_ONLY}


def merge(cfg: MergeConfig) -> dict[str, Any]:
    sets = [open_dataset(f) for f in cfg.files]
    try:
        first = sets[0]
        for ds in sets[1:]:
            for key in MUST_MATCH:
                a, b = first.attrs.get(key), ds.attrs.get(key)
                if not (a is None and b is None) and not np.array_equal(np.asarray(a), np.asarray(b)):
                    raise TpilError(f"{ds.path}: its {key} ({b!r}) differs from {first.path}'s ({a!r}); "
                                    "merge only shards of one collection")  # fmt: skip
            if _config_of(ds) != _config_of(first):
                raise TpilError(f"{ds.path}: was collected with other settings than {first.path}")
        owner: dict[str, str] = {}
        for ds in sets:
            for name in ds.names:
                if name in owner:
                    raise TpilError(f"{ds.path}: trajectory {name} is also in {owner[name]}")
                owner[name] = str(ds.path)
        attrs = {k: v for k, v in first.attrs.items() if k not in ("format", "format_version", "env_id",
                 "image_size", "fps", "config", "created_by", "num_trajectories", "shard")}  # fmt: skip
        by_name = {name: ds for ds in sets for name in ds.names}
        config = {**_config_of(first), "out": cfg.out}
        fps = float(first.attrs["fps"])
        with DatasetWriter(cfg.out, first.env_id, first.image_size, fps, config, cfg.overwrite, attrs) as w:
            for name in sorted(by_name):
                _copy(by_name[name].file["trajectories"][name], w.group, name)
    finally:
        for ds in sets:
            ds.close()
    with open_dataset(cfg.out) as ds:
        return ds.summary()


def _copy(src: h5py.Group, dest_parent: h5py.Group, name: str) -> None:
    """Copy one trajectory group with its datasets' chunking and compression."""
    dest_parent.file.copy(src, dest_parent, name=name)


def run_merge(cfg: MergeConfig) -> None:
    """``tpil merge``: join the shards, then print the dataset's summary."""
    print(format_summary(merge(cfg)))
