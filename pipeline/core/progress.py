"""Progress for long work: a live bar on a terminal, a few plain lines in a log.

tqdm redraws on every step by default, which fills a CI or `dvc repro` log with carriage
returns. Here the bar refreshes at most every `interval_s` seconds on a terminal; elsewhere
(a pipe, a file, CI) one plain line is printed every `interval_s` seconds and at the end.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from typing import TypeVar

from tqdm import tqdm

T = TypeVar("T")
INTERVAL_S = 5.0


def on_terminal() -> bool:
    return sys.stderr.isatty()


def progress(
    items: Iterable[T],
    desc: str,
    unit: str = "it",
    total: int | None = None,
    interval_s: float = INTERVAL_S,
    enabled: bool = True,
) -> Iterator[T]:
    """Iterate `items`, showing progress as the output allows."""
    if not enabled:
        yield from items
        return
    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    if on_terminal():
        yield from tqdm(items, desc=desc, unit=unit, total=total, mininterval=interval_s)
        return
    start = last = time.monotonic()
    done = 0
    for item in items:
        yield item
        done += 1
        now = time.monotonic()
        if now - last >= interval_s:
            last = now
            of = f"/{total}" if total else ""
            print(f"{desc}: {done}{of} {unit} ({now - start:.0f} s)", file=sys.stderr, flush=True)
    of = f"/{total}" if total else ""
    print(
        f"{desc}: {done}{of} {unit} done in {time.monotonic() - start:.1f} s",
        file=sys.stderr,
        flush=True,
    )
