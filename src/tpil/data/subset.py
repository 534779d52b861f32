"""A dataset holding the first N training trajectories of another, and all its test trajectories (the
paper's Fig. 5: success against the number of training trajectories, with the same test split)."""

from __future__ import annotations

import os
from pathlib import Path

import h5py

from tpil.data.dataset import open_dataset
from tpil.errors import TpilError


def write_subset(src: str | os.PathLike[str], out: str | os.PathLike[str], n_train: int) -> Path:
    """Copy ``src``'s root attributes, its first ``n_train`` train trajectories (in name order) and every
    test trajectory into ``out`` (written to a temporary name, then renamed)."""
    with open_dataset(src) as ds:
        train, test = ds.split_names("train"), ds.split_names("test")
    if not 1 <= n_train <= len(train):
        raise TpilError(f"{src}: has {len(train)} training trajectories, cannot take {n_train}")
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.name}.tmp-{os.getpid()}")
    try:
        with h5py.File(src, "r") as s, h5py.File(tmp, "w") as d:
            for k, v in s.attrs.items():
                d.attrs[k] = v
            g = d.create_group("trajectories")
            for name in train[:n_train] + test:
                s.copy(s["trajectories"][name], g, name=name)
            d.attrs["num_trajectories"] = len(g)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
