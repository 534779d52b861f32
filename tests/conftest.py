from __future__ import annotations

from pathlib import Path

import pytest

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
