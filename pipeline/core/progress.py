"""Progress that keeps logs small: a tqdm bar on a terminal, plain periodic lines elsewhere.

On a terminal the bar redraws at most every `TTY_INTERVAL_S` seconds (tqdm's mininterval;
postfix updates do not force a redraw). Written to a file or a pipe (`dvc repro > log`, CI)
there is no bar at all: one plain line every `LOG_INTERVAL_S` seconds while the loop runs,
and one at its end when `leave` is true. `RADAR_PROGRESS_S` overrides the plain interval.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterable, Iterator
from typing import IO, Any

TTY_INTERVAL_S = 2.0
LOG_INTERVAL_S = 30.0


def _is_tty(stream: IO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class progress:  # noqa: N801 - used like tqdm: `for x in progress(xs, desc=...)`
    def __init__(
        self,
        iterable: Iterable,
        desc: str = "",
        unit: str = "it",
        total: int | None = None,
        leave: bool = True,
        disable: bool = False,
        stream: IO | None = None,
        interval_s: float | None = None,
    ):
        self.iterable = iterable
        self.desc, self.unit, self.leave, self.disable = desc, unit, leave, disable
        self.stream = stream if stream is not None else sys.stderr
        if total is None and hasattr(iterable, "__len__"):
            total = len(iterable)  # type: ignore[arg-type]
        self.total = total
        self.n = 0
        self.postfix: dict[str, Any] = {}
        self.tty = _is_tty(self.stream)
        env = os.environ.get("RADAR_PROGRESS_S")
        self.interval_s = (
            interval_s if interval_s is not None else float(env) if env else LOG_INTERVAL_S
        )
        self._bar = None
        if self.tty and not disable:
            from tqdm import tqdm

            self._bar = tqdm(
                iterable,
                desc=desc,
                unit=unit,
                total=total,
                leave=leave,
                file=self.stream,
                mininterval=TTY_INTERVAL_S,
            )

    def __iter__(self) -> Iterator:
        if self._bar is not None:
            yield from self._bar
            return
        if self.disable:
            yield from self.iterable
            return
        t0 = last = time.monotonic()
        for item in self.iterable:
            yield item
            self.n += 1
            now = time.monotonic()
            if now - last >= self.interval_s:
                last = now
                self._line(now - t0)
        if self.leave:
            self._line(time.monotonic() - t0, done=True)

    def _line(self, elapsed: float, done: bool = False) -> None:
        of = f"/{self.total}" if self.total is not None else ""
        rate = f", {self.n / elapsed:.2f} {self.unit}/s" if elapsed > 0 else ""
        post = "".join(f", {k}={v}" for k, v in self.postfix.items())
        state = "done" if done else "..."
        print(
            f"{self.desc}: {self.n}{of} {self.unit} in {elapsed:.0f} s{rate}{post} {state}",
            file=self.stream,
            flush=True,
        )

    def set_postfix(self, **kw: Any) -> None:
        if self._bar is not None:
            self._bar.set_postfix(refresh=False, **kw)
        else:
            self.postfix = kw

    def write(self, msg: str) -> None:
        """Print a line without breaking a bar (tqdm.write on a terminal)."""
        if self._bar is not None:
            self._bar.write(msg, file=self.stream)
        else:
            print(msg, file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


def write(msg: str, stream: IO | None = None) -> None:
    """Print one line; tqdm.write when a bar may be on screen."""
    stream = stream if stream is not None else sys.stderr
    if _is_tty(stream):
        from tqdm import tqdm

        tqdm.write(msg, file=stream)
    else:
        print(msg, file=stream, flush=True)
