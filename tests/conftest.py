from __future__ import annotations

import os
from pathlib import Path

import pytest

if "PYTEST_XDIST_WORKER" in os.environ and hasattr(os, "sched_setaffinity"):
    # one core per xdist worker (and the processes its tests start): two workers whose torch each spins
    # on both cores made 6-second tests take a minute
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) >= 2:
        index = int(os.environ["PYTEST_XDIST_WORKER"].removeprefix("gw") or 0)
        os.sched_setaffinity(0, {cores[index % len(cores)]})

from tpil.data.collect import CollectConfig, collect


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """5 Panda trajectories, 3 TPV views, 32x32, 12 steps each (4 train / 1 test)."""
    out = tmp_path_factory.mktemp("data") / "tiny.h5"
    collect(
        CollectConfig(
            trajectories=5, views=3, size=32, out=str(out), workers=1, env_kwargs={"max_steps": 12}
        ),
        progress=False,
    )
    return out
