"""The README's results come from results/: its "Results at a glance" block is what
scripts/readme_results.py builds from the JSON there."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_readme_results_are_the_results_folders() -> None:
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "readme_results.py"), "--check"],
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    assert r.returncode == 0, r.stderr
