"""One resumable store of a table's (row, seed) records, for every reproduction table.

A record is the result a table keeps of one (row, seed), with the fingerprint of what produced it (the
resolved training config, or the budgets of an imitation run). It is looked up, in this order:

1. the (row, seed)'s run folder, through the table's own reader (what the run itself wrote);
2. the ledger folder, ``OUT/ledger/TABLE/ROW-sSEED.json``, one file per record, written atomically as the
   (row, seed) finishes: shards of one table writing into one results folder, on one machine or over a
   shared file system, never write the same file;
3. the table's JSON (records carried to another machine, or made before this store existed).

A record counts only when its fingerprint is the one asked for. Before a (row, seed) runs, it is claimed:
``ROW-sSEED.claim`` is created with ``O_CREAT | O_EXCL``, which exactly one process wins, so two shards
never run the same (row, seed); a claim whose process is gone (on this machine) is taken over.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from tpil import checkpoint as ckpt
from tpil.errors import TpilError
from tpil.outputs import create_exclusive, read_claim, stale

Record = dict[str, Any]
BOOK_KEYS = ("row", "seed", "fingerprint")  # the ledger's own fields of a record, not the table's
Records = dict[str, dict[int, Record]]  # row -> seed -> record
RunReader = Callable[[str, int], "Record | None"]  # (row, seed) -> the record its run folder holds


def parse_shard(text: str) -> tuple[int, int]:
    """``i/n`` -> (i, n), 0 <= i < n; ``""`` -> (0, 1), the whole table."""
    if not text:
        return 0, 1
    m = re.fullmatch(r"(\d+)/(\d+)", text.strip())
    if not m or not 0 <= int(m.group(1)) < int(m.group(2)):
        raise TpilError(f"--shard must be i/n with 0 <= i < n (such as 0/2), got {text!r}")
    return int(m.group(1)), int(m.group(2))


def shard_of(items: list[Any], shard: str) -> list[Any]:
    """Every n-th of ``items``, starting at the i-th (``shard`` ``i/n``): the shards of one list are
    disjoint and together are the list."""
    i, n = parse_shard(shard)
    return items[i::n]


def _key(row: str) -> str:
    """A file name for a row's name (rows of Tables I and II are named with spaces and ``+``)."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", row)


class Ledger:
    """The records of table ``table`` in results folder ``out``.

    :param legacy: the records of the table's JSON (row -> seed -> record, each with its ``fingerprint``).
    :param from_run: the record a finished run folder holds for (row, seed), with its ``fingerprint``.
    :param restore: applied to a record read from the ledger folder (JSON keeps NaN as null).
    """

    def __init__(self, out: str | Path, table: str, legacy: Callable[[], Records] | None = None,
                 from_run: RunReader | None = None, restore: Callable[[Record], Record] | None = None
                 ) -> None:  # fmt: skip
        self.dir = Path(out) / "ledger" / table
        self._legacy_fn = legacy
        self._legacy: Records | None = None
        self.from_run = from_run
        self.restore = restore or (lambda r: r)

    def path(self, row: str, seed: int) -> Path:
        return self.dir / f"{_key(row)}-s{seed}.json"

    def legacy(self) -> Records:
        if self._legacy is None:
            self._legacy = self._legacy_fn() if self._legacy_fn else {}
        return self._legacy

    def get(self, row: str, seed: int, fingerprint: Any) -> Record | None:
        """The (row, seed)'s record made with ``fingerprint``, from the first source that has one."""
        for rec in self._candidates(row, seed):
            if rec is not None and rec.get("fingerprint") == fingerprint:
                return bare(rec)
        return None

    def _candidates(self, row: str, seed: int) -> Iterator[Record | None]:
        if self.from_run is not None:
            yield self.from_run(row, seed)
        yield self._read(self.path(row, seed))
        yield self.legacy().get(row, {}).get(seed)

    def _read(self, path: Path) -> Record | None:
        try:
            rec = json.loads(path.read_text())
        except (OSError, ValueError):
            return None  # absent, or torn by a writer that is not tpil's (tpil's writes are atomic)
        return self.restore(rec) if isinstance(rec, dict) and rec.get("row") is not None else None

    def put(self, row: str, seed: int, fingerprint: Any, record: Record) -> Record:
        """Keep the record of a finished (row, seed) (atomically: a temporary file, then a rename)."""
        rec = {**record, "row": row, "seed": seed, "fingerprint": fingerprint}
        self.dir.mkdir(parents=True, exist_ok=True)
        ckpt.write_json(self.path(row, seed), rec)
        return bare(rec)

    def records(self, fingerprint_of: Callable[[str, int], Any] | None = None) -> Records:
        """Every record of the ledger folder and the table's JSON (the folder's first), each counted only
        with ``fingerprint_of(row, seed)`` when that is given."""
        out: Records = {}
        files = sorted(self.dir.glob("*-s*.json")) if self.dir.is_dir() else []
        found = [r for r in (self._read(f) for f in files) if r is not None]
        found += [rec for seeds in self.legacy().values() for rec in seeds.values()]
        for rec in found:
            row, seed = str(rec["row"]), int(rec["seed"])
            if fingerprint_of is not None and rec.get("fingerprint") != fingerprint_of(row, seed):
                continue
            out.setdefault(row, {}).setdefault(seed, rec)
        return out

    def bare_records(self, fingerprint_of: Callable[[str, int], Any]) -> Records:
        """:meth:`records` with ``fingerprint_of``, without the ledger's own fields."""
        return {
            r: {s: bare(rec) for s, rec in seeds.items()} for r, seeds in self.records(fingerprint_of).items()
        }

    def acquire(self, row: str, seed: int) -> bool:
        """Claim (row, seed) before running it: True for exactly one process until it releases it."""
        self.dir.mkdir(parents=True, exist_ok=True)
        path = self.dir / f"{_key(row)}-s{seed}.claim"
        return create_exclusive(path) or _take_over(path)

    def release(self, row: str, seed: int) -> None:
        (self.dir / f"{_key(row)}-s{seed}.claim").unlink(missing_ok=True)

    @contextmanager
    def claim(self, row: str, seed: int) -> Iterator[bool]:
        """``with ledger.claim(row, seed) as mine:``: :meth:`acquire`, released when the block ends."""
        mine = self.acquire(row, seed)
        try:
            yield mine
        finally:
            if mine:
                self.release(row, seed)


def bare(rec: Record) -> Record:
    """A record as its table keeps it: without the ledger's row, seed and fingerprint."""
    return {k: v for k, v in rec.items() if k not in BOOK_KEYS}


def _take_over(path: Path) -> bool:
    """A claim left by a process of this machine that is gone (a kill -9) is taken over; one made on
    another machine never is: its process may still be running there."""
    if not stale(read_claim(path)):
        return False
    path.unlink(missing_ok=True)
    return create_exclusive(path)
