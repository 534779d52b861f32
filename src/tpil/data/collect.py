"""Run an oracle expert and record synchronized FPV + TPV frames, actions and per-step state.

Trajectory ``i`` is seeded with ``seed + i``, so a file's content does not depend on how many worker
processes made it. Workers each own one environment; the parent writes the HDF5 file in order.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
from collections.abc import Generator
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
from tqdm import tqdm

from tpil.data.dataset import DatasetWriter, assign_split, open_dataset
from tpil.data.siblings import Job, check_displaced, expert_for, plan, sibling_attrs
from tpil.data.summary import format_summary
from tpil.envs import adapter_of, env_class, register, resolve
from tpil.envs import make as make_registered
from tpil.envs import make_expert as expert_of
from tpil.envs.cameras import rig_to_json
from tpil.errors import TpilError


@dataclass(frozen=True)
class CollectConfig:
    """What ``tpil collect`` records.

    :param env: short name (``panda``) or Gymnasium id (``tpil/PandaPick-v0``).
    :param trajectories: number of expert trajectories.
    :param views: number of third-person views (the first ``views`` cameras of the env's rig; 0: all
        of them).
    :param size: image side in pixels (16..512; the models take 16, 32, 64, 128 or 256).
    :param out: output ``.h5`` path.
    :param seed: trajectory ``i`` uses ``seed + i``; the train/test split is seeded with ``seed`` too.
    :param test_fraction: share of trajectories kept for test (the paper keeps 20%).
    :param workers: worker processes (0: all cores, at most one per trajectory).
    :param overwrite: replace an existing ``out``.
    :param quiet: no progress bar.
    :param env_kwargs: extra keyword arguments for the environment.
    :param rig: the third-person rig of an env with named rigs: ``train`` (the one models train on),
        ``unseen`` (other fixed poses, to measure generalisation) or ``random`` (each trajectory's own poses,
        drawn around the workspace; Panda).
    :param rig_param: ``--rig random``'s distribution, NAME=LO:HI or NAME=VALUE (repeatable): yaw, pitch
        (degrees), distance (m), jitter (m, of the look-at point), fov (degrees); see docs/panda.md.
    :param shard: ``i/n``: record only trajectories i, i+n, i+2n, ... of the full run (the same names,
        seeds and split); ``tpil merge`` joins the shards into the file one run would have written.
    :param compression: image compression in the file: lzf (fast), gzip (smaller) or none.
    :param chunk_frames: frames per HDF5 chunk (1: cheapest random reads, for streaming large datasets).
    :param after_success: frames kept after the expert's first successful frame (0: the trajectory ends on
        it; negative: the full episode; ``None``: the env's ``demo_after_success`` default).
    :param expert_noise: share of the expert's actions replaced by random ones (seeded by the trajectory's
        seed; the executed action is recorded): frames off the expert's paths for a representation to
        train on. 0 for demonstrations.
    :param off_path: off-path siblings of every train-split trajectory: its episode with the expert's
        hand 2-10 cm off the path, or 4-10 cm off and back (docs/dataset.md), for ``tpil train
        --hard-negatives``. The test split stays the expert's.
    """

    env: str = "panda"
    trajectories: int = 30
    views: int = 0
    size: int = 64
    out: str = "data/panda.h5"
    seed: int = 0
    test_fraction: float = 0.2
    workers: int = 0
    overwrite: bool = False
    quiet: bool = False
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    after_success: int | None = None
    rig: str = "train"
    rig_param: tuple[str, ...] = field(default=(), metadata={"append": True, "metavar": "NAME=LO:HI"})
    shard: str = ""
    compression: str = "lzf"
    chunk_frames: int = 16
    expert_noise: float = 0.0
    off_path: int = 0

    def __post_init__(self) -> None:
        """The checks that need no env (the env name and the number of views are checked by
        :func:`validate`, which builds the env)."""
        if self.trajectories < 1:
            raise TpilError(f"--trajectories must be at least 1, got {self.trajectories}")
        if self.views < 0:
            raise TpilError(f"--views must be 0 (all the rig's cameras) or more, got {self.views}")
        if not 16 <= self.size <= 512:
            raise TpilError(f"--size must be between 16 and 512 pixels, got {self.size}")
        if not 0.0 <= self.test_fraction < 1.0:  # False for NaN too
            raise TpilError(f"--test-fraction must be in [0, 1), got {self.test_fraction}")
        if self.seed < 0:
            raise TpilError(f"--seed must be 0 or more, got {self.seed}")
        if self.workers < 0:
            raise TpilError(f"--workers must be 0 (all cores) or more, got {self.workers}")
        self.shard_of()  # checks the form
        if self.compression not in ("lzf", "gzip", "none"):
            raise TpilError(f"--compression must be lzf, gzip or none, got {self.compression!r}")
        if self.chunk_frames < 1:
            raise TpilError(f"--chunk-frames must be at least 1, got {self.chunk_frames}")
        if not 0.0 <= self.expert_noise <= 1.0:  # False for NaN too
            raise TpilError(f"--expert-noise must be a share in [0, 1], got {self.expert_noise}")
        if not 0 <= self.off_path <= 16:
            raise TpilError(f"--off-path must be 0 (none) to 16 siblings per trajectory, got {self.off_path}")

    def shard_of(self) -> tuple[int, int]:
        """``(i, n)`` of ``--shard i/n``; ``(0, 1)`` for a whole run."""
        if not self.shard:
            return 0, 1
        a, sep, b = self.shard.partition("/")
        if not (sep and a.isdigit() and b.isdigit() and 0 <= int(a) < int(b)):
            raise TpilError(f"--shard must be i/n with 0 <= i < n (such as 0/2), got {self.shard!r}")
        return int(a), int(b)

    def indices(self) -> list[int]:
        """The trajectory indices this run records."""
        i, n = self.shard_of()
        return list(range(i, self.trajectories, n))


def resolve_env_id(name: str) -> str:
    try:
        return resolve(name)
    except ValueError as e:
        raise TpilError(f"ENV: {e}") from None


def make_env(env_id: str, size: int, env_kwargs: dict[str, Any]) -> Any:
    """The unwrapped env (collection uses its camera and state methods)."""
    return make_registered(env_id, image_size=size, **env_kwargs).unwrapped


def make_expert(env: Any) -> Any:
    try:
        return expert_of(env)
    except ValueError as e:
        raise TpilError(str(e)) from None


def env_rigs(env_id: str) -> tuple[str, ...]:
    """The named rigs of an env (without building it)."""
    adapter = adapter_of(env_id)
    return adapter.rigs if adapter is not None else tuple(getattr(env_class(env_id), "rigs", ()))


def env_kwargs_of(cfg: CollectConfig) -> dict[str, Any]:
    """The env arguments of a collection: ``env_kwargs`` plus the rig (for envs with named rigs)."""
    extra: dict[str, Any] = {"rig": cfg.rig} if cfg.rig != "train" else {}
    if cfg.rig_param:
        extra["random_rig"] = rig_params(cfg.rig_param)
    return cfg.env_kwargs | extra


def rig_params(items: tuple[str, ...]) -> dict[str, Any]:
    """``--rig-param``'s NAME=LO:HI / NAME=VALUE items as ``{name: [lo, hi]}`` / ``{name: value}``."""
    out: dict[str, Any] = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            nums = [float(x) for x in value.split(":")] if sep else []
        except ValueError:
            nums = []
        if not nums or len(nums) > 2:
            raise TpilError(
                f"--rig-param: expected NAME=LO:HI or NAME=VALUE (such as pitch=-60:-20), got {item!r}"
            )
        out[name.strip()] = nums if len(nums) == 2 else nums[0]
    return out


def _check_random_rig(cfg: CollectConfig, env_id: str) -> None:
    """``--rig-param`` only with Panda's ``--rig random``, naming known parameters, and drawing cameras that
    see the workspace (Panda's tray)."""
    if cfg.rig_param and (cfg.rig != "random" or adapter_of(env_id) is not None):
        raise TpilError(f"--rig-param: only Panda's --rig random has a distribution to set; got {cfg.env} "
                        f"--rig {cfg.rig}")  # fmt: skip
    if cfg.rig != "random" or adapter_of(env_id) is not None:
        return
    from tpil.envs.panda.rigs import RandomRig  # only Panda has a random rig today

    try:
        dist = RandomRig.from_dict(rig_params(cfg.rig_param))
    except (ValueError, TypeError) as e:
        raise TpilError(f"--rig-param {e}") from None
    blind = dist.blind_parameters()
    if blind:
        share = dist.seeing_share()
        raise TpilError(
            f"--rig-param {', '.join(blind)}: only {share:.0%} of the cameras this random rig draws see the "
            "tray (at least 95% must); narrow the range back towards the default (docs/panda.md)"
        )


def rig_size(env_id: str, cfg: CollectConfig | None = None) -> int:
    env = make_env(env_id, 16, {} if cfg is None else env_kwargs_of(cfg))
    try:
        return len(env.tpv_cameras)
    finally:
        env.close()


def after_success_frames(env: Any, after_success: int | None) -> int | None:
    """Resolve ``CollectConfig.after_success`` for ``env``: ``None`` means keep the full episode."""
    n = getattr(env, "demo_after_success", None) if after_success is None else after_success
    return None if n is None or n < 0 else int(n)


def rollout(env: Any, expert: Any, seed: int, views: int, after_success: int | None = None,
            noise: float = 0.0) -> dict[str, Any]:  # fmt: skip
    """One expert episode. Frame ``t`` is the observation the expert acted on with ``actions[t]``; with
    ``noise``, that share of the actions is the action space's random sample instead (seeded by ``seed``).

    With ``after_success = n`` the trajectory stops ``n`` frames after the first frame whose state is a
    success (that frame included), so a demonstration does not end in a long stretch of the expert
    idling at the goal; ``None`` records the full ``max_steps`` episode."""
    obs, info = env.reset(seed=seed)
    expert.reset()
    rng = np.random.default_rng(seed) if noise else None
    if noise:
        env.action_space.seed(seed)
    view_idx = list(range(views))
    fpv, tpv, actions = [], [], []
    states: dict[str, list[Any]] = {}
    success = bool(info["is_success"])
    first_success = 0 if success else None
    for _ in range(env.max_steps):
        fpv.append(obs)
        tpv.append(env.render_tpv(view_idx))
        for k, v in asdict(env.state()).items():
            states.setdefault(k, []).append(v)
        action = expert.act()
        if rng is not None and rng.random() < noise:
            action = env.action_space.sample()
        actions.append(action)
        if (
            after_success is not None
            and first_success is not None
            and len(fpv) - 1 - first_success >= after_success
        ):
            break
        obs, _, terminated, truncated, info = env.step(action)
        if info["is_success"] and first_success is None:
            first_success = len(fpv)
        success = success or bool(info["is_success"])
        if terminated or truncated:
            break
    return {
        "fpv": np.stack(fpv),
        "tpv": np.stack(tpv, axis=1),  # (V, T, H, W, 3)
        "actions": np.stack(actions),
        "states": {k: np.asarray(v) for k, v in states.items()},
        "success": success,
        "final_continuous_reward": float(info["continuous_reward"]),
        "tpv_cameras": rig_to_json(env.tpv_cameras[:views]),  # drawn per episode in some envs
        "tpv_view_matrices": env.tpv_view_matrices()[:views],
        "tpv_projection_matrices": env.tpv_projection_matrices()[:views],
    }


_WORKER: dict[str, Any] = {}


def _worker_init(env_id: str, size: int, env_kwargs: dict[str, Any], adapter: Any) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the parent alone unwinds
    if adapter is not None:  # an outside env defined in the parent (a script, a test): registered here too
        register(adapter.fn)
    env = make_env(env_id, size, env_kwargs)
    _WORKER["env"] = env
    _WORKER["expert"] = make_expert(env)


def _worker_rollout(args: Job) -> dict[str, Any]:
    env = _WORKER["env"]
    return rollout(env, expert_for(env, _WORKER["expert"], args[4]), *args[:4])


def _rollouts(cfg: CollectConfig, env_id: str, jobs: list[Job]) -> Generator[dict[str, Any], None, None]:
    workers = cfg.workers or mp.cpu_count() or 1
    workers = max(1, min(workers, len(jobs)))
    if workers == 1:
        env = make_env(env_id, cfg.size, env_kwargs_of(cfg))
        expert = make_expert(env)
        try:
            for job in jobs:
                yield rollout(env, expert_for(env, expert, job[4]), *job[:4])
        finally:
            env.close()
        return
    ctx = mp.get_context("spawn")
    # The workers are started with SIGINT ignored, a disposition that survives exec: Python then installs
    # no KeyboardInterrupt handler in them, so a Ctrl-C that lands while a worker is still importing does
    # not print its traceback. A Ctrl-C during the few milliseconds of the start itself is lost.
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        pool = ctx.Pool(workers, initializer=_worker_init,
                        initargs=(env_id, cfg.size, env_kwargs_of(cfg), _shipped(env_id)))  # fmt: skip
    finally:
        signal.signal(signal.SIGINT, previous)
    with pool:
        yield from pool.imap(_worker_rollout, jobs)


def _shipped(env_id: str) -> Any:
    """An adapted env's adapter for the worker processes, in Gymnasium's ``CloudpickleWrapper`` (the
    library's, as SB3's ``SubprocVecEnv`` ships its env factories), so that one defined in a script or a
    test travels by value; None for tpil's own envs. Process-to-process only: nothing is read from disk."""
    adapter = adapter_of(env_id)
    if adapter is None:
        return None
    from gymnasium.vector.utils import CloudpickleWrapper

    return CloudpickleWrapper(adapter)  # type: ignore[arg-type]


def validate(cfg: CollectConfig) -> tuple[str, int]:
    """Check the flags before anything is written; returns the resolved env id and its rig's size."""
    env_id = resolve_env_id(cfg.env)
    adapter = adapter_of(env_id)
    if adapter is not None:
        problem = adapter.check_rig(cfg.rig)
        if problem:
            raise TpilError(f"--rig: {problem}")
    elif cfg.rig != "train" and cfg.rig not in (rigs := env_rigs(env_id)):
        raise TpilError(
            f"--rig: {env_id} has no rig {cfg.rig!r}"
            + (
                f"; choose one of {', '.join(rigs)}"
                if rigs
                else "; its cameras are drawn anew for every trajectory"
            )
        )
    _check_random_rig(cfg, env_id)
    n = rig_size(env_id, cfg)
    if not 0 <= cfg.views <= n:
        raise TpilError(f"--views must be between 1 and {n} (the cameras of {env_id}), got {cfg.views}")
    return env_id, n


ROLLOUT_ATTRS = ("success", "final_continuous_reward", "tpv_view_matrices", "tpv_projection_matrices",
                 "tpv_cameras")  # fmt: skip


def collect(cfg: CollectConfig, progress: bool = True) -> dict[str, Any]:
    """Record ``cfg.trajectories`` expert trajectories into ``cfg.out``. Returns the file's summary."""
    env_id, n = validate(cfg)
    cfg = replace(cfg, views=cfg.views or n)  # 0 (all) recorded as the number it stands for
    names = [f"traj_{i:04d}" for i in range(cfg.trajectories)]
    split = assign_split(names, cfg.test_fraction, cfg.seed)
    probe = make_env(env_id, cfg.size, env_kwargs_of(cfg))
    check_displaced(probe, env_id, cfg.off_path)
    rig = rig_to_json(probe.tpv_cameras[: cfg.views])
    fps = float(probe.metadata.get("render_fps", 0))
    rig_kind = getattr(probe, "tpv_rig", "fixed")
    after = after_success_frames(probe, cfg.after_success)
    probe.close()
    config = {**asdict(cfg), "env_id": env_id, "after_success": -1 if after is None else after}
    config.pop("shard")  # a shard's file describes the run it is part of; its attrs say which shard
    config.pop("quiet")  # how the command printed, not what it recorded
    attrs = {"tpv_rig": rig_kind, "split_seed": cfg.seed, "test_fraction": cfg.test_fraction, "rig": cfg.rig}
    if rig_kind == "fixed":
        attrs["tpv_cameras"] = rig
    if cfg.shard:
        attrs["shard"] = cfg.shard
    with DatasetWriter(cfg.out, env_id, cfg.size, fps, config, cfg.overwrite, attrs, cfg.compression,
                       cfg.chunk_frames) as writer:  # fmt: skip
        jobs = plan(cfg.indices(), cfg.seed, cfg.views, after, cfg.expert_noise, cfg.off_path, split)
        bar = tqdm(total=len(jobs), desc=f"collect {cfg.env}", unit="traj", disable=not progress)
        n_frames = 0
        rollouts = _rollouts(cfg, env_id, [job for _, _, job in jobs])
        try:
            for (name, i, job), r in zip(jobs, rollouts, strict=True):
                attrs = {"seed": cfg.seed + i, "split": split[names[i]], **sibling_attrs(job[4], names[i]),
                         **{k: r[k] for k in ROLLOUT_ATTRS}}  # fmt: skip
                writer.write_trajectory(name, r["fpv"], r["tpv"], r["actions"], r["states"], attrs)
                n_frames += r["fpv"].shape[0] * (1 + r["tpv"].shape[0])
                bar.update(1)
                bar.set_postfix(frames=n_frames)

        finally:
            rollouts.close()  # an interrupt stops the worker pool here, not at garbage collection
        bar.close()

    with open_dataset(cfg.out) as ds:
        return ds.summary()


def run_collect(cfg: CollectConfig) -> None:
    """``tpil collect``: record, then print the dataset's summary."""
    print(format_summary(collect(cfg, progress=not cfg.quiet)))
