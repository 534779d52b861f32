"""The reproduction ledger: records keyed by fingerprint, atomic claims, shards that split a table and
converge in one results folder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tpil.errors import TpilError
from tpil.reproduce.ledger import Ledger, parse_shard, shard_of


def test_shards_are_disjoint_and_cover_the_list() -> None:
    items = list(range(7))
    parts = [shard_of(items, f"{i}/3") for i in range(3)]
    assert parts == [[0, 3, 6], [1, 4], [2, 5]] and sorted(sum(parts, [])) == items
    assert shard_of(items, "") == items and parse_shard("") == (0, 1)
    for bad in ("2/2", "1", "-1/2", "a/b", "1/0"):
        with pytest.raises(TpilError, match="--shard must be i/n"):
            parse_shard(bad)


def test_a_record_counts_only_with_its_fingerprint_and_the_sources_keep_their_order(tmp_path: Path) -> None:
    legacy = {"row a": {0: {"row": "row a", "seed": 0, "fingerprint": {"steps": 2}, "x": "json"}}}
    run = {("row a", 1): {"row": "row a", "seed": 1, "fingerprint": {"steps": 2}, "x": "run"}}
    book = Ledger(tmp_path, "t", legacy=lambda: legacy, from_run=lambda r, s: run.get((r, s)))
    assert book.get("row a", 0, {"steps": 2})["x"] == "json"
    assert book.get("row a", 0, {"steps": 3}) is None  # another budget: not this table's record
    book.put("row a", 0, {"steps": 2}, {"x": "ledger"})
    assert book.get("row a", 0, {"steps": 2})["x"] == "ledger"  # the ledger folder before the JSON
    assert book.get("row a", 1, {"steps": 2})["x"] == "run"  # the run folder first
    assert json.loads((tmp_path / "ledger" / "t" / "row_a-s0.json").read_text())["fingerprint"] == {
        "steps": 2
    }
    assert {s: r["x"] for s, r in book.records()["row a"].items()} == {0: "ledger"}
    assert book.records(lambda r, s: {"steps": 9}) == {}


def test_a_claim_is_held_by_one_process_and_a_dead_ones_is_taken_over(tmp_path: Path) -> None:
    book = Ledger(tmp_path, "t")
    with book.claim("r", 0) as mine:
        assert mine
        assert not Ledger(tmp_path, "t").acquire("r", 0)  # anyone else, while it is held
    assert book.acquire("r", 0)
    book.release("r", 0)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True).stdout.strip()  # fmt: skip
    claim = tmp_path / "ledger" / "t" / "r-s1.claim"
    claim.write_text(json.dumps({"host": os.uname().nodename, "pid": int(dead)}))  # left by a kill -9
    assert book.acquire("r", 1)
    claim.write_text(json.dumps({"host": "some-other-host", "pid": int(dead)}))  # may still run there
    assert not Ledger(tmp_path, "t").acquire("r", 1)


def _table1(tiny: Path, out: Path, *extra: str) -> subprocess.Popen[str]:
    argv = [sys.executable, "-m", "tpil.cli", "reproduce", "--table", "1", "--data", str(tiny), "--out",
            str(out), "--steps", "2", "--seeds", "0", "--jobs", "1", *extra]  # fmt: skip
    for kv in ("k=4", "xi=2", "groups=2", "h_groups=2", "h_views=2", "width=4", "precision=fp32",
               "channels_last=off", "threads=1"):  # fmt: skip
        argv += ["--set", kv]
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_two_shards_into_one_folder_give_the_records_of_one_call(tiny_dataset: Path, tmp_path: Path) -> None:
    shards = [_table1(tiny_dataset, tmp_path / "shared", "--shard", f"{i}/2") for i in range(2)]
    for p in shards:
        out, err = p.communicate(timeout=900)
        assert p.returncode == 0, err[-2000:]
    whole = _table1(tiny_dataset, tmp_path / "whole")
    assert whole.communicate(timeout=900)[0] and whole.returncode == 0
    check = _table1(tiny_dataset, tmp_path / "shared")  # reads every record back, trains nothing
    out, _ = check.communicate(timeout=900)
    assert out.count("(finished before)") == 5 and "claimed" not in out
    got = json.loads((tmp_path / "shared" / "table1.json").read_text())
    want = json.loads((tmp_path / "whole" / "table1.json").read_text())
    assert [(r["row"], r["per_seed"]) for r in got["rows"]] == [
        (r["row"], r["per_seed"]) for r in want["rows"]
    ]
    ledger = sorted(p.name for p in (tmp_path / "shared" / "ledger" / "table1").iterdir())
    assert len(ledger) == 5 and all(n.endswith("-s0.json") for n in ledger)  # no claim left behind
