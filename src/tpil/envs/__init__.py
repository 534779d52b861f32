"""Environments (PyBullet, Gymnasium API), their camera rigs and oracle experts, and the adapter that
brings outside envs in (:mod:`tpil.envs.adapter`; Meta-World through it, :mod:`tpil.envs.metaworld`).

Importing this package (or ``tpil``) registers every id in :data:`ENV_IDS` with Gymnasium, by string entry
points: PyBullet is imported only when an env is made. Adapted envs are registered by :func:`register`, or
found when first asked for (:func:`resolve`): ``metaworld/TASK``, and the ``tpil.envs`` entry points of
installed packages.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import inspect
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import gymnasium as gym

if TYPE_CHECKING:
    from tpil.envs.adapter import EnvAdapter


@dataclass(frozen=True)
class EnvEntry:
    """One environment: its Gymnasium id, its class, its oracle expert, the off-path behaviours of the
    reward check and its displaced expert (``module:Name`` entry points, imported only when used; "" for
    none)."""

    env_id: str
    entry_point: str
    expert: str
    off_path: str = ""
    displaced: str = ""


ENVS: dict[str, EnvEntry] = {
    "panda": EnvEntry(
        "tpil/PandaPick-v0",
        "tpil.envs.panda:PandaPickEnv",
        "tpil.envs.panda:PandaPickExpert",
        "tpil.envs.panda.expert:off_path_experts",
        "tpil.envs.panda.expert:displaced_expert",
    ),  # fmt: skip
    "blockworld": EnvEntry(
        "tpil/BlockWorldReach-v0",
        "tpil.envs.blockworld:BlockWorldReachEnv",
        "tpil.envs.blockworld:BlockWorldExpert",
    ),
}
ENV_IDS: dict[str, str] = {name: e.env_id for name, e in ENVS.items()}
ENTRY_POINTS: dict[str, str] = {e.env_id: e.entry_point for e in ENVS.values()}
ADAPTERS: dict[str, EnvAdapter] = {}  # Gymnasium id -> the adapter of an outside env
PROVIDERS = {"metaworld/": "tpil.envs.metaworld"}  # name prefixes whose adapters tpil builds on demand


def register(adapter: EnvAdapter) -> str:
    """Make an adapted env known to tpil and Gymnasium (idempotent); returns its Gymnasium id."""
    from tpil.envs.adapter import AdaptedEnv

    env_id = adapter.env_id
    ADAPTERS[env_id] = adapter
    ENV_IDS[adapter.name] = env_id
    if env_id not in gym.registry:
        gym.register(id=env_id, entry_point=lambda **kw: AdaptedEnv(adapter, **kw),
                     kwargs={"max_steps": adapter.max_steps}, disable_env_checker=True)  # fmt: skip
    return env_id


def resolve(name: str) -> str:
    """The Gymnasium id of an env name or id: ours, a registered adapter, one a provider builds
    (``metaworld/TASK``) or a ``tpil.envs`` entry point. ``ValueError`` names what is known."""
    if name in ENV_IDS:
        return ENV_IDS[name]
    if name in ENTRY_POINTS or name in ADAPTERS:
        return name
    for prefix, module in PROVIDERS.items():
        short = name.removeprefix("tpil/").replace("-", "/", 1) if name.startswith("tpil/") else name
        if short.startswith(prefix):
            return register(importlib.import_module(module).adapter(short[len(prefix) :]))
    for ep in importlib.metadata.entry_points(group="tpil.envs"):
        if name in (ep.name, "tpil/" + ep.name.replace("/", "-")):
            return register(ep.load())
    known = ", ".join(sorted(ENV_IDS) + [p + "TASK" for p in PROVIDERS])
    raise ValueError(f"unknown environment {name!r}; choose one of: {known}")


def adapter_of(env_id: str) -> EnvAdapter | None:
    """The adapter of an adapted env id or name, registered first where a provider or an entry point
    builds it (None for tpil's own envs and unknown names)."""
    if env_id not in ADAPTERS:
        try:
            env_id = resolve(env_id)
        except ValueError:
            return None
    return ADAPTERS.get(env_id)


def make(env_id: str, **kwargs: Any) -> Any:
    """``gym.make`` of a tpil env id, registering an adapted env first where needed."""
    return gym.make(resolve(env_id), **kwargs)


def _load(entry_point: str) -> Any:
    module, _, name = entry_point.partition(":")
    return getattr(importlib.import_module(module), name)


def env_class(env_id: str) -> Any:
    """The class registered for ``env_id`` (imports its module)."""
    if env_id in ADAPTERS:
        from tpil.envs.adapter import AdaptedEnv

        return AdaptedEnv
    if env_id not in ENTRY_POINTS:
        raise ValueError(f"unknown environment {env_id!r}; known: {', '.join(ENTRY_POINTS)}")
    return _load(ENTRY_POINTS[env_id])


def make_expert(env: Any) -> Any:
    """The oracle expert of an (unwrapped) tpil env, found through :data:`ENVS` (an adapted env makes its
    own)."""
    if hasattr(env, "make_expert"):
        return env.make_expert()
    for entry in ENVS.values():
        if isinstance(env, _load(entry.entry_point)):
            return _load(entry.expert)(env)
    raise ValueError(f"no oracle expert for {type(env).__name__}; add its env to tpil.envs.ENVS")


def make_off_path(env: Any, demo_length: int) -> dict[str, Any]:
    """Scripted behaviours of an (unwrapped) env that look like its expert's without doing the task,
    ``{name: expert-like object with .reset() and .act()}`` (empty where the env has none)."""
    for entry in ENVS.values():
        if entry.off_path and isinstance(env, _load(entry.entry_point)):
            return dict(_load(entry.off_path)(env, demo_length))
    return {}


def make_displaced(env: Any, offset: Any, recover_after: int | None = None) -> Any | None:
    """The expert of an (unwrapped) env with its hand ``offset`` (x, y, z metres) off its path, or, with
    ``recover_after``, off it for that many steps of its approach and then back to the task; None where
    the env cannot place its hand (an adapted env provides ``make_displaced_expert``)."""
    offset = tuple(float(x) for x in offset)
    if hasattr(env, "make_displaced_expert"):
        return env.make_displaced_expert(offset, recover_after)
    for entry in ENVS.values():
        if entry.displaced and isinstance(env, _load(entry.entry_point)):
            return _load(entry.displaced)(env, offset, recover_after)
    return None


def default_max_steps(env_id: str) -> int:
    """The episode length an env id uses when ``max_steps`` is not given."""

    from gymnasium.envs.registration import load_env_creator

    spec = gym.spec(resolve(env_id))
    if "max_steps" in spec.kwargs:
        return int(spec.kwargs["max_steps"])
    ep = spec.entry_point
    creator = load_env_creator(ep) if isinstance(ep, str) else ep
    if creator is None:
        raise ValueError(f"{env_id} has no entry point")
    return int(inspect.signature(creator).parameters["max_steps"].default)


def register_envs() -> None:
    """Register the tpil environments with Gymnasium (idempotent)."""
    for env_id, entry_point in ENTRY_POINTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point, max_episode_steps=None, disable_env_checker=True)


register_envs()
