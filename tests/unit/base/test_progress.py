"""core.base.progress: quiet logs: plain periodic lines off a terminal, slow bars on one."""

from __future__ import annotations

import io

from pipeline.core.base.progress import INTERVAL_S, progress


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_off_a_terminal_one_line_at_the_end_of_a_fast_loop():
    out = io.StringIO()
    bar = progress(range(1000), desc="epoch 1/4", unit="batch", stream=out)
    for _ in bar:
        bar.set_postfix(loss="0.1234")
    lines = out.getvalue().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("epoch 1/4: 1000/1000 batch, loss=0.1234 done in ")
    assert "\r" not in out.getvalue()


def test_off_a_terminal_periodic_lines_and_nothing_when_not_leaving():
    out = io.StringIO()
    assert list(progress(range(5), desc="x", stream=out, interval_s=0.0, leave=False)) == [
        0,
        1,
        2,
        3,
        4,
    ]
    assert len(out.getvalue().splitlines()) == 5
    quiet = io.StringIO()
    list(progress(range(5), desc="x", stream=quiet, leave=False))
    assert quiet.getvalue() == ""


def test_disabled_prints_nothing():
    out = _Tty()
    assert list(progress(range(3), stream=out, enabled=False)) == [0, 1, 2]
    assert out.getvalue() == ""


def test_on_a_terminal_a_tqdm_bar_that_redraws_at_most_every_few_seconds():
    out = _Tty()
    bar = progress(range(20000), desc="sim", stream=out)
    assert bar._bar is not None and bar._bar.mininterval == INTERVAL_S >= 2.0
    for _ in bar:
        bar.set_postfix(loss=1.0)
    # a fast loop: the first draw and the final one, not one per iteration
    assert out.getvalue().count("\r") <= 4


def test_off_a_terminal_each_periodic_line_says_elapsed_time_and_eta():
    out = io.StringIO()
    list(progress(range(4), desc="classify r", unit="batch", stream=out, interval_s=0.0))
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("classify r: 1/4 batch (elapsed ") and ", ETA " in lines[0]
    assert lines[-1].startswith("classify r: 4/4 batch done in ")
    # no total: the elapsed time alone
    out = io.StringIO()
    list(progress(iter(range(2)), desc="write", stream=out, interval_s=0.0, leave=False))
    assert "(elapsed " in out.getvalue() and "ETA" not in out.getvalue()
