"""The documents' results come from results/: the "Results at a glance" block of README.md and
BENCHMARKS.md is what scripts/readme_results.py builds from the JSON there, and BENCHMARKS.md's marked
tables are what scripts/fill_benchmarks.py builds."""

from __future__ import annotations

import re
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


def anchor(heading: str) -> str:
    """GitHub's anchor of a markdown heading: lower case, punctuation dropped, spaces as hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_every_link_into_benchmarks_names_a_section() -> None:
    """README.md's and BENCHMARKS.md's links to a BENCHMARKS.md section (``BENCHMARKS.md#anchor``, or
    ``#anchor`` inside it) point at a heading it has."""
    text = (ROOT / "BENCHMARKS.md").read_text()
    headings = {anchor(h) for h in re.findall(r"^#{2,4} (.+)$", text, flags=re.M)}
    assert anchor("Fig. 5, Panda: success against the number") == "fig-5-panda-success-against-the-number"
    links = re.findall(r"BENCHMARKS\.md#([\w-]+)", (ROOT / "README.md").read_text() + text)
    links += re.findall(r"\]\(#([\w-]+)\)", text)
    assert links and not sorted(set(links) - headings)


def test_no_document_links_to_a_file_the_repository_does_not_have() -> None:
    """Every relative markdown link of README.md, BENCHMARKS.md and docs/ (``[text](path)``) names a file
    or folder that exists."""
    missing = []
    for doc in [ROOT / "README.md", ROOT / "BENCHMARKS.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", doc.read_text()):
            outside = target.startswith(("http://", "https://", "mailto:"))
            if not outside and not (doc.parent / target).exists():
                missing.append(f"{doc.relative_to(ROOT)}: {target}")
    assert not missing, missing
