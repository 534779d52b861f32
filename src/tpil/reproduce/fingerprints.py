"""A kept representation's fingerprint (``fingerprint.json`` beside its weights): what it was made from (how
its dataset was collected, which trajectories it trained on, its training settings), so that a table
reuses it only where it would train the same one again."""

from __future__ import annotations

import json
from dataclasses import MISSING, asdict, fields
from pathlib import Path
from typing import Any

from tpil.data.dataset import open_dataset
from tpil.errors import TpilError
from tpil.train import TrainConfig

# what a representation's fingerprint keeps of its dataset's collect config, and leaves out of its train
# config (paths and run-time settings that do not change the weights)
DATA_FINGERPRINT = ("env", "trajectories", "views", "size", "seed", "test_fraction", "rig", "rig_param",
                    "expert_noise", "off_path", "after_success", "env_kwargs")  # fmt: skip
TRAIN_RUNTIME = ("data", "out", "device", "threads", "eval_every", "ckpt_every", "stream", "val_data")
FINGERPRINT = "fingerprint.json"
TRAIN_DEFAULTS = {f.name: f.default for f in fields(TrainConfig) if f.default is not MISSING}


def fingerprint(data: str, tc: TrainConfig) -> dict[str, Any]:
    """What a representation is made from: its dataset (how it was collected, its env, its test
    trajectories and how many training ones: a Fig. 5 subset keeps its source's collect config) and its
    training settings."""
    with open_dataset(data) as ds:
        made = ds.config
        data_fp = {k: made.get(k) for k in DATA_FINGERPRINT}
        if not data_fp.get("off_path"):  # none: as datasets made before --off-path existed say it
            data_fp.pop("off_path")
        experts = [n for n in ds.split_names("train") if "sibling" not in ds[n].attrs]  # not off-path ones
        data_fp |= {"env_id": ds.env_id, "image_size": ds.image_size, "test": ds.split_names("test"),
                    "train_trajectories": len(experts)}  # fmt: skip
    train_fp = {k: v for k, v in asdict(tc).items() if k not in TRAIN_RUNTIME}
    return json.loads(json.dumps({"data": data_fp, "train": train_fp}))


def data_mismatch(have: dict[str, Any], want: dict[str, Any]) -> str | None:
    """The first data key on which a kept fingerprint differs from the one asked for (None: the same).
    ``train_trajectories`` counts only where the kept one records it (fingerprints written before it
    existed came from whole datasets)."""
    for key in sorted(set(have) | set(want)):
        if key == "train_trajectories" and key not in have:
            continue
        if have.get(key) != want.get(key):
            return key
    return None


def _train_mismatch(have: dict[str, Any], want: dict[str, Any]) -> str | None:
    """The first training setting on which a kept fingerprint differs from the one asked for."""
    for key in sorted(set(have) | set(want)):
        if key not in have and want[key] == TRAIN_DEFAULTS.get(key):
            continue  # a setting added since, at its default: the weights are what it would make
        if have.get(key) != want.get(key):
            return key
    return None


def check_fingerprint(path: Path, want: dict[str, Any]) -> None:
    """Refuse, in one line, a kept representation made from other data or settings than asked."""
    f = path / FINGERPRINT
    if not f.exists():
        return  # trained here before fingerprints were kept: nothing to compare
    have = json.loads(f.read_text())
    for part, differ in (("data", data_mismatch), ("train", _train_mismatch)):
        key = differ(have.get(part, {}), want[part])
        if key is not None:
            a, b = have.get(part, {}).get(key), want[part].get(key)
            what = "data" if part == "data" else "settings"
            raise TpilError(f"{path}: made from other {what} than this table asks ({part} {key}: {a!r} "
                            f"there, {b!r} here); delete it to train it again, or give the data it was "
                            "made from")  # fmt: skip
