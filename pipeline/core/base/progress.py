"""Progress for long work: a live bar on a terminal, a few plain lines in a log.

tqdm redraws on every step by default, which fills a CI or `dvc repro` log with carriage
returns. Here the bar refreshes at most every `interval_s` seconds on a terminal (postfix
updates do not force a redraw); elsewhere (a pipe, a file, CI) one plain line is printed every
`interval_s` seconds and one at the end (unless `leave=False`). `RADAR_PROGRESS_S` overrides
the default interval.

    for x in progress(items, desc="simulate", unit="rec"): ...
    bar = progress(range(n), desc="epoch 1", unit="batch", leave=False)
    for b in bar: bar.set_postfix(loss=...)
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterable, Iterator
from typing import IO, Any

INTERVAL_S = 5.0


def on_terminal(stream: IO | None = None) -> bool:
    stream = stream if stream is not None else sys.stderr
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def default_interval_s() -> float:
    env = os.environ.get("RADAR_PROGRESS_S")
    return float(env) if env else INTERVAL_S


class progress:  # noqa: N801 - used like tqdm: `for x in progress(xs, desc=...)`
    """Iterate `items`, showing progress as the output allows."""

    def __init__(
        self,
        items: Iterable,
        desc: str = "",
        unit: str = "it",
        total: int | None = None,
        interval_s: float | None = None,
        enabled: bool = True,
        leave: bool = True,
        stream: IO | None = None,
    ):
        self.items = items
        self.desc, self.unit, self.enabled, self.leave = desc, unit, enabled, leave
        self.stream = stream if stream is not None else sys.stderr
        if total is None and hasattr(items, "__len__"):
            total = len(items)  # type: ignore[arg-type]
        self.total = total
        self.interval_s = default_interval_s() if interval_s is None else interval_s
        self.n = 0
        self.postfix: dict[str, Any] = {}
        self._bar = None
        if enabled and on_terminal(self.stream):
            from tqdm import tqdm

            self._bar = tqdm(
                items,
                desc=desc,
                unit=unit,
                total=total,
                leave=leave,
                file=self.stream,
                mininterval=self.interval_s,
            )

    def __iter__(self) -> Iterator:
        if self._bar is not None:
            yield from self._bar
            return
        if not self.enabled:
            yield from self.items
            return
        start = last = time.monotonic()
        for item in self.items:
            yield item
            self.n += 1
            now = time.monotonic()
            if now - last >= self.interval_s:
                last = now
                self._line(f"({eta(now - start, self.n, self.total)})")
        if self.leave:
            self._line(f"done in {time.monotonic() - start:.1f} s")

    def _eta(self, elapsed: float) -> str:
        """ ", ETA <s> s" from the mean time per item so far, where the total is known."""
        if not self.total or not self.n or self.n >= self.total:
            return ""
        return f", ETA {elapsed / self.n * (self.total - self.n):.0f} s"

    def _line(self, when: str) -> None:
        of = f"/{self.total}" if self.total else ""
        post = "".join(f", {k}={v}" for k, v in self.postfix.items())
        print(f"{self.desc}: {self.n}{of} {self.unit}{post} {when}", file=self.stream, flush=True)

    def set_postfix(self, **kw: Any) -> None:
        if self._bar is not None:
            self._bar.set_postfix(refresh=False, **kw)
        else:
            self.postfix = kw


def eta(elapsed_s: float, done: int, total: int | None) -> str:
    """`elapsed 12 s, ETA 30 s` (the ETA from the mean rate so far; none without a total)."""
    out = f"elapsed {elapsed_s:.0f} s"
    if total and done:
        out += f", ETA {max(0.0, elapsed_s / done * (total - done)):.0f} s"
    return out


def write(msg: str, stream: IO | None = None) -> None:
    """Print one line without breaking a bar that may be on screen (tqdm.write)."""
    stream = stream if stream is not None else sys.stderr
    if on_terminal(stream):
        from tqdm import tqdm

        tqdm.write(msg, file=stream)
    else:
        print(msg, file=stream, flush=True)
