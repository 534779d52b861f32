"""What every figure shares: a display-free pyplot and an atomic save (temp name, then rename)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from tpil.outputs import DISK_ERRORS, disk_error


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, path: str | os.PathLike[str], dpi: int = 100) -> Path:
    """Write ``fig`` to ``path`` through a temporary name and close it; the folder is made here, so a
    command that is refused before its first figure leaves no folder behind."""
    plt = pyplot()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.stem}.tmp-{os.getpid()}{out.suffix}")
    try:
        fig.savefig(tmp, dpi=dpi)
        os.replace(tmp, out)
    except OSError as e:
        if e.errno in DISK_ERRORS:
            raise disk_error(e, out) from None
        raise
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return out
