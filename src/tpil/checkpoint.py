"""Run directories: ``config.json`` (the resolved config), ``model.safetensors`` (weights),
``trainer.safetensors`` + ``trainer.json`` (optimizer, RNG and step, for ``--resume``).

Nothing here unpickles: loading a checkpoint never executes code. Every file is written to a temporary
name and renamed, so a run killed mid-save keeps its previous checkpoint.
"""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file

from tpil.errors import TpilError
from tpil.outputs import DISK_ERRORS, disk_error

CONFIG = "config.json"
WEIGHTS = "model.safetensors"
TRAINER = "trainer.safetensors"
TRAINER_JSON = "trainer.json"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _os_error_of(e: Exception) -> OSError | None:
    """The OSError inside a safetensors error (it reports I/O errors as text: ``... (os error 28)``)."""
    m = re.search(r"os error (\d+)", str(e))
    return OSError(int(m.group(1)), os.strerror(int(m.group(1)))) if m else None


def _atomic(path: Path, write: Any) -> None:
    """Write through a temporary name, then rename; the file gets the usual permissions (0644 under the
    common umask: safetensors alone creates 0600 files)."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except (OSError, SafetensorError) as e:  # a full disk, a size limit, a read-only folder: one line
        err = e if isinstance(e, OSError) else _os_error_of(e)
        if err is not None and err.errno in DISK_ERRORS:
            raise disk_error(err, path) from None
        raise
    finally:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:  # a read-only folder: nothing was made there
            pass


def _finite(obj: Any) -> Any:
    """NaN and infinities become null: JSON has no such numbers (Python would write invalid JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


def write_json(path: Path, obj: Any) -> None:
    """Valid JSON (non-finite numbers as null), written atomically."""
    text = json.dumps(_finite(obj), indent=2, sort_keys=True, allow_nan=False)
    _atomic(path, lambda p: Path(p).write_text(text))


def read_json(path: str | os.PathLike[str]) -> Any:
    """A JSON file tpil wrote; one clear error when it is missing or not JSON."""
    p = Path(path)
    try:
        return json.loads(p.read_text())
    except FileNotFoundError:
        raise TpilError(f"{p}: does not exist") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise TpilError(f"{p}: not valid JSON ({e}); was it written by tpil?") from None


def save_weights(run: Path, model: torch.nn.Module) -> None:
    state = {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items()}
    _atomic(run / WEIGHTS, lambda p: save_file(state, str(p)))


def save_trainer(
    run: Path, optimizer: torch.optim.Optimizer, generator: torch.Generator, meta: dict[str, Any],
    model: torch.nn.Module | None = None,
) -> None:  # fmt: skip
    """Optimizer tensors, the torch generator and (given ``model``) the weights into safetensors, with the
    hyper-parameters, step and the sampler's numpy state in its metadata; ``trainer.json`` mirrors that
    metadata for people. ``trainer.safetensors`` is written last and alone decides what ``--resume`` reads,
    so a kill -9 between the checkpoint's files leaves the previous checkpoint whole."""
    sd = optimizer.state_dict()
    tensors: dict[str, torch.Tensor] = {"rng.torch": generator.get_state()}
    scalars: dict[str, dict[str, Any]] = {}
    for idx, st in sd["state"].items():
        for key, val in st.items():
            if isinstance(val, torch.Tensor):
                tensors[f"optim.{idx}.{key}"] = val.detach().contiguous().cpu()
            else:
                scalars.setdefault(str(idx), {})[key] = val
    if model is not None:
        for k, v in model.state_dict().items():
            tensors[f"model.{k}"] = v.detach().contiguous().cpu()
    full = {**meta, "param_groups": sd["param_groups"], "optim_scalars": scalars}
    write_json(run / TRAINER_JSON, full)
    text = json.dumps(_finite(full), allow_nan=False)
    _atomic(run / TRAINER, lambda p: save_file(tensors, str(p), metadata={"tpil_trainer": text}))


def load_trainer(
    run: Path,
    optimizer: torch.optim.Optimizer,
    generator: torch.Generator,
    model: torch.nn.Module | None = None,
) -> dict[str, Any]:
    """The optimiser, RNG and sampler state of ``--resume``; a missing or damaged checkpoint is one line."""
    try:
        meta = json.loads((run / TRAINER_JSON).read_text())
        tensors = load_file(str(run / TRAINER))
        with safe_open(str(run / TRAINER), "pt") as f:
            inside = (f.metadata() or {}).get("tpil_trainer")
        if inside is not None:  # the state that was saved with these tensors (trainer.json may be newer)
            meta = json.loads(inside)
        if not isinstance(meta, dict) or not isinstance(meta.get("param_groups"), list):
            raise ValueError("no param_groups")
        if model is not None and any(k.startswith("model.") for k in tensors):
            model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")})
        return _restore(meta, tensors, optimizer, generator)
    except (OSError, ValueError, KeyError, TypeError, RuntimeError, SafetensorError) as e:
        raise TpilError(
            f"{run}: its trainer checkpoint ({TRAINER_JSON}, {TRAINER}) is missing or damaged ({e}); "
            "train again without --resume"
        ) from None


def _restore(
    meta: dict[str, Any], tensors: dict[str, torch.Tensor], optimizer: torch.optim.Optimizer,
    generator: torch.Generator,
) -> dict[str, Any]:  # fmt: skip
    state: dict[int, dict[str, Any]] = {}
    for name, val in tensors.items():
        if name.startswith("optim."):
            _, idx, key = name.split(".", 2)
            state.setdefault(int(idx), {})[key] = val
    for idx, sc in meta.get("optim_scalars", {}).items():
        state.setdefault(int(idx), {}).update(sc)
    optimizer.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
    generator.set_state(tensors["rng.torch"])
    return dict(meta)


def read_config(run: str | os.PathLike[str]) -> dict[str, Any]:
    """The run's config; raises a clear error if ``run`` is not a trained run directory."""
    r = Path(run)
    if not r.is_dir():
        raise TpilError(f"{r}: not a run directory (create one with `tpil train --out {r}`)")
    if not (r / CONFIG).exists() or not (r / WEIGHTS).exists():
        raise TpilError(
            f"{r}: not a run directory: it has no {CONFIG} and {WEIGHTS} (train it with `tpil train`)"
        )
    try:
        config = json.loads((r / CONFIG).read_text())
    except json.JSONDecodeError as e:
        raise TpilError(f"{r / CONFIG}: not valid JSON ({e.msg} at line {e.lineno})") from None
    sections = ("model", "train", "data")
    if not isinstance(config, dict) or not all(isinstance(config.get(k), dict) for k in sections):
        raise TpilError(f"{r / CONFIG}: not a tpil run config (a JSON object with model, train and data "
                        "sections); retrain the run or restore the file")  # fmt: skip
    return config


def load_weights(run: Path, model: torch.nn.Module) -> None:
    try:
        state = load_file(str(run / WEIGHTS))
    except Exception as e:  # safetensors raises its own error types
        raise TpilError(f"{run / WEIGHTS}: not a readable safetensors file ({e})") from None
    try:
        missing, unexpected = model.load_state_dict(state, strict=False)
    except RuntimeError as e:  # a tensor of another shape
        first = str(e).split("size mismatch for ", 1)[-1].split("\n")[0][:160]
        raise TpilError(
            f"{run / WEIGHTS}: weights do not fit the model {CONFIG} describes ({first})"
        ) from None
    if missing or unexpected:
        raise TpilError(
            f"{run / WEIGHTS}: weights do not match the model in {CONFIG} "
            f"(missing {list(missing)[:3]}, unexpected {list(unexpected)[:3]})"
        )
