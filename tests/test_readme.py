"""The documents' results come from results/: the "Results at a glance" block of README.md and
BENCHMARKS.md is what scripts/readme_results.py builds from the JSON there, and BENCHMARKS.md's marked
tables are what scripts/fill_benchmarks.py builds."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("script", ["readme_results.py", "fill_benchmarks.py"])
def test_the_documents_results_are_the_results_folders(script: str) -> None:
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / script), "--check"],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
