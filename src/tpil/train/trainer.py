"""The training loop: data in, a run directory out (weights, trainer state, TensorBoard, summary).

The objectives are in :mod:`tpil.train.objectives`, the configuration in :mod:`tpil.train.config`; this
module owns the optimiser, the sampler, checkpoints (bit-exact resume) and logging.
"""

from __future__ import annotations

import math
import os
import time
from contextlib import AbstractContextManager, nullcontext
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from tpil import checkpoint as ckpt
from tpil.data.dataset import open_dataset
from tpil.data.samplers import FrameStore, MultiViewSampler
from tpil.errors import DatasetError, TpilError
from tpil.evaluate import evaluate_model
from tpil.models import build, resolve_device
from tpil.outputs import Claim, prepare_output_dir
from tpil.train.adversary import CameraAdversary
from tpil.train.config import TrainConfig, uses_h_groups
from tpil.train.distributed import World
from tpil.train.objectives import OBJECTIVES
from tpil.train.prefetch import Prefetch


class _NoWriter:
    """TensorBoard on the ranks that do not log."""

    def add_scalar(self, *a: Any, **k: Any) -> None:
        pass

    def close(self) -> None:
        pass


class TrainingDiverged(TpilError):
    """A loss became NaN or infinite; the last good checkpoint is kept."""


def autocast(cfg: TrainConfig, device: torch.device | None = None) -> AbstractContextManager[Any]:
    if cfg.precision == "bf16":
        return torch.autocast(device.type if device is not None else "cpu", dtype=torch.bfloat16)
    return nullcontext()


def seed_everything(seed: int) -> torch.Generator:
    torch.manual_seed(seed)
    return torch.Generator().manual_seed(seed)


def _compute_settings(cfg: TrainConfig, resume: bool) -> TrainConfig:
    """``precision`` and ``channels_last`` decided for this machine, and recorded so in the run's config.
    On ``--resume`` an ``auto`` keeps what the run was trained with (a run trained before ``auto`` existed,
    or on another machine, goes on as it began)."""
    if resume and cfg.out and (Path(cfg.out) / ckpt.CONFIG).exists():
        old = TrainConfig.from_dict(ckpt.read_config(cfg.out)["train"])
        cfg = replace(
            cfg,
            precision=old.precision if cfg.precision == "auto" else cfg.precision,
            channels_last=old.channels_last if cfg.channels_last == "auto" else cfg.channels_last,
        )
    return cfg.resolved()


def prepare_run(cfg: TrainConfig, resume: bool, overwrite: bool) -> Path:
    run = Path(cfg.out)
    if resume:
        Claim(run).hold_until_exit()  # two resumes of one run would interleave their checkpoints
        saved = ckpt.read_config(run)
        if not (run / ckpt.TRAINER).exists():
            raise TpilError(f"{run}: has no {ckpt.TRAINER} to resume from")
        old = TrainConfig.from_dict(saved["train"])
        changed = [
            f.name
            for f in fields(cfg)
            if f.name not in ("steps", "out", "device", "stream", "val_data")
            and getattr(old, f.name) != getattr(cfg, f.name)
        ]
        if changed:
            raise TpilError(
                f"--resume: {run} was trained with other settings ({', '.join(changed)}); "
                "drop them or use a new --out"
            )
        return run
    if run.is_dir() and any(run.iterdir()) and not overwrite:
        raise TpilError(f"--out: {run} is not empty; pass --overwrite to replace it or --resume to continue")
    return prepare_output_dir(run, "train", inputs=[cfg.data], overwrite=overwrite)


def dataset_paths(data: str | os.PathLike[str], run: Path) -> dict[str, str]:
    """Where a run finds its dataset: the absolute path, and the path from the run directory (so a
    project folder moved as a whole keeps working)."""
    absolute = Path(data).resolve()
    return {"path": str(absolute), "path_from_run": os.path.relpath(absolute, run.resolve())}


@dataclass
class _Data:
    train: FrameStore
    test: FrameStore
    env_id: str
    size: int
    streamed: Any = None  # the open dataset a streamed train split reads from
    val: FrameStore | None = (
        None  # the evaluations during training: val_data's trajectories, or the test split
    )

    def close(self) -> None:
        if self.streamed is not None:
            self.streamed.close()
            self.streamed = None


def available_memory() -> int:
    """Bytes of memory available now (Linux: MemAvailable), or a large number where unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 1 << 62


def _split_bytes(ds: Any, split: str) -> int:
    return int(sum(np.prod(ds[n].fpv.shape) + np.prod(ds[n].tpv.shape) for n in ds.split_names(split)))


def _load_data(cfg: TrainConfig) -> _Data:
    ds = open_dataset(cfg.data)
    stream = False
    try:
        size = ds.image_size
        if not ds.split_names("test"):
            raise DatasetError(f"{cfg.data}: has no test split; re-collect with --test-fraction > 0")
        stream = cfg.stream == "on" or (
            cfg.stream == "auto" and _split_bytes(ds, "train") > available_memory() // 2
        )
        train = FrameStore.stream(ds, "train") if stream else FrameStore.load(ds, "train")
        data = _Data(train, FrameStore.load(ds, "test"), ds.env_id, size, ds if stream else None)
    finally:
        if not stream:
            ds.close()
    try:
        _check_data(cfg, data)
        data.val = _load_val(cfg, data) if cfg.val_data else data.test
    except TpilError:
        data.close()
        raise
    return data


def _load_val(cfg: TrainConfig, data: _Data) -> FrameStore:
    if not Path(cfg.val_data).is_file():
        raise DatasetError(f"--val-data: {cfg.val_data} does not exist; collect it with `tpil collect` "
                           "(new trajectories, the same cameras)")  # fmt: skip
    with open_dataset(cfg.val_data) as ds:
        if ds.image_size != data.size or ds.env_id != data.env_id:
            raise DatasetError(
                f"--val-data: {cfg.val_data} holds {ds.env_id} images of {ds.image_size}x{ds.image_size}; "
                f"the training data {cfg.data} holds {data.env_id} images of {data.size}x{data.size}"
            )
        return FrameStore.load(ds, "all")


def _check_data(cfg: TrainConfig, data: _Data) -> None:
    if cfg.model != "tcn-single" and data.train.num_views < 1:
        raise DatasetError(f"{cfg.data}: --model {cfg.model} needs TPV views; the data has none")
    if uses_h_groups(cfg) and data.train.num_views < 2:
        raise DatasetError(
            f"{cfg.data}: --model dual-ae with --v-dim {cfg.v_dim} needs at least 2 TPV views for the state "
            f"permutation; the data has {data.train.num_views} (use --v-dim 0 or more views)"
        )
    if cfg.xi >= data.train.min_length:
        raise TpilError(
            f"--xi: {cfg.xi} steps is not shorter than the shortest training trajectory "
            f"({data.train.min_length} frames of {cfg.data}), so no frame would have a negative; lower it"
        )
    cfg.model_spec(data.size)  # checks the image size before anything is written


@dataclass
class _State:
    """What a checkpoint holds besides the weights."""

    start: int = 0
    history: list[dict[str, Any]] = field(default_factory=list)
    loss_history: list[float] = field(default_factory=list)  # loss/total of every step, across resumes


def _sampler(cfg: TrainConfig, store: FrameStore) -> MultiViewSampler:
    """The train split's sampler; data it cannot sample is refused naming the file."""
    try:
        return MultiViewSampler(
            store,
            groups=cfg.groups,
            k=cfg.k,
            xi=cfg.xi,
            pos_window=cfg.pos_window,
            h_groups=cfg.h_groups if uses_h_groups(cfg) else 0,
            h_views=max(2, min(cfg.h_views, store.num_views)),
            seed=cfg.seed,
            shift=cfg.shift,
            color=cfg.color,
            hard=cfg.hard_negatives,
            hard_min=cfg.hard_min,
        )
    except DatasetError as e:
        raise DatasetError(f"{cfg.data}: {e}") from None


def train(
    cfg: TrainConfig, resume: bool = False, overwrite: bool = False, progress: bool = True
) -> dict[str, Any]:
    """Train one representation; returns the final test-split evaluation summary."""
    data = _load_data(cfg)
    try:
        return _train(cfg, data, resume, overwrite, progress)
    finally:
        data.close()


def _train(cfg: TrainConfig, data: _Data, resume: bool, overwrite: bool, progress: bool) -> dict[str, Any]:
    cfg = _compute_settings(cfg, resume)
    device = resolve_device(cfg.device)
    world = World.from_env(device)
    if world.size > 1:
        if device.type == "cuda":
            device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        h_groups = cfg.h_groups if uses_h_groups(cfg) else 0
        if cfg.groups % world.size or h_groups % world.size:
            raise TpilError(f"--groups {cfg.groups} and --h-groups {h_groups} must be multiples of "
                            f"the {world.size} processes (equal slices of the global batch)")  # fmt: skip
    sampler = _sampler(cfg, data.train)  # refuses data it cannot sample before the run directory exists
    run = prepare_run(cfg, resume, overwrite) if world.main else Path(cfg.out)
    world.barrier()  # the run directory exists before any rank reads it
    cores = len(os.sched_getaffinity(0))  # the cores this job may use (a SLURM allocation, taskset)
    torch.set_num_threads(cfg.threads or max(1, cores // world.size))
    gen = seed_everything(cfg.seed)
    model = build(cfg.model_spec(data.size)).to(device)  # initialised on the CPU: the same weights anywhere
    if cfg.nhwc:
        model = model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    adversary = CameraAdversary(cfg.h_dim, data.train.num_views, cfg.camera_adv) if cfg.camera_adv else None
    trained = _with_adversary(model, adversary.to(device) if adversary is not None else None)
    optimizer = torch.optim.Adam(trained.parameters(), lr=cfg.lr)
    state = _State()
    if resume:
        ckpt.load_weights(run, model)
        meta = ckpt.load_trainer(run, optimizer, gen, trained)  # its weights: saved with the optimizer
        sampler.set_state(meta["sampler"])
        if int(meta["step"]) > cfg.steps:
            raise TpilError(f"--steps {cfg.steps}: {run} has already trained {meta['step']} steps; "
                            "--resume continues to a larger --steps")  # fmt: skip
        state = _State(int(meta["step"]), list(meta.get("history", [])),
                       [float(x) for x in meta.get("loss_history", [])])  # fmt: skip
    data_info = {**dataset_paths(cfg.data, run), "env_id": data.env_id, "image_size": data.size}
    config = {"train": asdict(cfg), "data": data_info, "model": cfg.model_spec(data.size).to_json()}
    if world.main:
        ckpt.write_json(run / ckpt.CONFIG, config)
    t0 = time.perf_counter()
    curve_on = data.val if data.val is not None else data.test
    parts = (model, adversary)
    _loop(cfg, run, parts, optimizer, gen, sampler, curve_on, state, progress and world.main, device, world)
    if not world.main:
        world.close()
        return {}
    final = evaluate_model(model, data.test)
    final["steps"] = cfg.steps
    final["train_seconds"] = time.perf_counter() - t0
    history_on = str(Path(cfg.val_data).resolve()) if cfg.val_data else "test split"
    summary = {
        **final,
        "history": state.history,
        "history_data": history_on,
        "loss_history": state.loss_history,
    }
    ckpt.write_json(run / "train_summary.json", summary)
    world.close()
    return final


def _with_adversary(model: nn.Module, adversary: CameraAdversary | None) -> nn.Module:
    """What the optimiser and the trainer checkpoint hold: the model, and the camera adversary when on
    (its weights then in the checkpoint as ``model.adversary.*``, never in ``model.safetensors``)."""
    return model if adversary is None else nn.ModuleDict({"model": model, "adversary": adversary})


def _images(batch: Any) -> int:
    """Frames one step encodes: the contrastive groups' FPV and TPV frames, and the permutation groups'."""
    return int(batch.fpv.shape[0] * batch.fpv.shape[1] * 2 + batch.h_tpv.shape[0] * batch.h_tpv.shape[1])


def _evaluate(writer: Any, model: nn.Module, curve_on: FrameStore, state: _State, done: int) -> None:
    """The training curve's point at step ``done``: TensorBoard and the run's ``history``."""
    ev = evaluate_model(model, curve_on)
    for key in ("alignment_error", "cycle_error", "kendall_tau"):
        writer.add_scalar(f"eval/{key}", ev[key], done)
    state.history.append({"step": done, "alignment_error": ev["alignment_error"]})


def _loop(
    cfg: TrainConfig,
    run: Path,
    parts: tuple[nn.Module, CameraAdversary | None],
    optimizer: torch.optim.Optimizer,
    gen: torch.Generator,
    sampler: MultiViewSampler,
    curve_on: FrameStore,
    state: _State,
    progress: bool,
    device: torch.device,
    world: World,
) -> None:
    """Steps ``state.start .. cfg.steps``: sample, objective, NaN guard, Adam, log, evaluate, checkpoint.
    ``parts``: the model and the training-only camera adversary (None when off)."""
    model, adversary = parts
    trained = _with_adversary(model, adversary)
    from torch.utils.tensorboard import SummaryWriter

    writer: Any = (
        SummaryWriter(str(run / "tb"), purge_step=state.start or None) if world.main else _NoWriter()
    )
    objective = OBJECTIVES[cfg.model]
    good_step = state.start
    batches = Prefetch(sampler, cfg.steps - state.start)
    drawn = sampler.state()  # the sampler's state after the batches consumed so far

    bar = tqdm(range(state.start, cfg.steps), desc=f"train {cfg.model}", unit="step", disable=not progress,
               initial=state.start, total=cfg.steps)  # fmt: skip
    t0, n_images = time.perf_counter(), 0
    try:
        for step in bar:
            batch, drawn = batches.next()
            local = batch if world.size == 1 else batch.shard(world.rank, world.size)
            model.train()
            with autocast(cfg, device):
                loss, metrics = objective(model, local, cfg, gen, adversary)
            _check_finite(loss, metrics, step, good_step, run)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            world.average_gradients(trained)
            optimizer.step()
            metrics = world.mean(metrics)
            state.loss_history.append(metrics["loss/total"])
            n_images += _images(batch)
            done = step + 1
            if done % 10 == 0 or done == cfg.steps:
                for key, val in metrics.items():
                    writer.add_scalar(key, val, done)
                writer.add_scalar("speed/images_per_s", n_images / (time.perf_counter() - t0), done)
                bar.set_postfix(loss=f"{metrics['loss/total']:.3g}")
            if world.main and (done % cfg.eval_every == 0 or done == cfg.steps):
                _evaluate(writer, model, curve_on, state, done)
            if world.main and (done % cfg.ckpt_every == 0 or done == cfg.steps):
                _checkpoint(run, (model, trained), optimizer, gen, drawn, state, done)
                good_step = done
    finally:
        batches.stop()
        bar.close()
        writer.close()


def _checkpoint(
    run: Path,
    models: tuple[nn.Module, nn.Module],
    optimizer: torch.optim.Optimizer,
    gen: torch.Generator,
    drawn: Any,
    state: _State,
    done: int,
) -> None:
    """The weights (``models[0]``, the model) and the trainer state (``models[1]``: what the optimiser
    trains, the model and the camera adversary when on) after step ``done``."""
    meta = {"step": done, "sampler": drawn, "history": state.history, "loss_history": state.loss_history}
    ckpt.save_weights(run, models[0])
    ckpt.save_trainer(run, optimizer, gen, meta, models[1])


def _check_finite(
    loss: torch.Tensor, metrics: dict[str, float], step: int, good_step: int, run: Path
) -> None:
    bad = [k for k, v in metrics.items() if not math.isfinite(v)] or ["loss/total"]
    if not torch.isfinite(loss) or not all(math.isfinite(v) for v in metrics.values()):
        raise TrainingDiverged(
            f"{bad[0]} is {metrics.get(bad[0], float(loss.detach()))} at step {step}; stopped, the last good "
            f"checkpoint (step {good_step}) is kept in {run}. Lower --lr or use --precision fp32"
        )
