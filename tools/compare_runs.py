"""Compare two output folders of the same seeded job file by file ("no result changes").

Run:  python tools/compare_runs.py BEFORE AFTER

Every file of either folder is compared byte for byte, except

- ``timing.json`` (the run's own times: the one file meant to differ), and
- SQLite stores (``history.sqlite``): their SQL dump is compared with the
  date-times masked, since a session records when it was taken.

Prints one line per file that differs or exists on one side only, then a
count; exit status 0 when every compared file is identical, 1 otherwise.
"""

from __future__ import annotations

import re
import sqlite3
import sys
from pathlib import Path

SKIP = {"timing.json"}
_STAMP = re.compile(r"\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}:\d{2}(?:\.\d+)?(?:[+-]\d{2}:\d{2}|Z)?")


def _sqlite_dump(path: Path) -> str:
    con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        return _STAMP.sub("<time>", "\n".join(con.iterdump()))
    finally:
        con.close()


def same(a: Path, b: Path) -> bool:
    """Whether two files hold the same results (module docstring)."""
    if a.suffix == ".sqlite":
        return _sqlite_dump(a) == _sqlite_dump(b)
    return a.read_bytes() == b.read_bytes()


def compare(before: Path, after: Path) -> tuple[list[str], int]:
    """Lines naming the files that differ, and the number of files compared."""
    rel = lambda root: {p.relative_to(root) for p in root.rglob("*") if p.is_file()}  # noqa: E731
    a, b = rel(before), rel(after)
    lines, n = [], 0
    for p in sorted(a | b):
        if p.name in SKIP:
            continue
        if p not in b or p not in a:
            lines.append(f"only in {before if p in a else after}: {p}")
            continue
        n += 1
        if not same(before / p, after / p):
            lines.append(f"differs: {p}")
    return lines, n


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.splitlines()[2].strip(), file=sys.stderr)
        return 2
    lines, n = compare(Path(argv[0]), Path(argv[1]))
    for line in lines:
        print(line)
    print(f"{n} files compared, {len(lines)} differ or are missing (timing.json not compared)")
    return 0 if not lines else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
