"""Progress of the long commands (train, eval, experiments): a bar with ETA on a terminal, plain lines elsewhere.

A small helper rather than tqdm (not installed here, and not worth a dependency for one line):
on a TTY the bar is redrawn in place (``\\r``) on the last line, cut to the terminal's width, and
an update's detail scrolls above it as its own line; otherwise (a log file, a pipe, the tests)
every update is one plain line, bar and detail together, so logs stay greppable.

    bar = ProgressBar(6000, "eval", unit="trials")
    bar.start()
    bar.update(200, detail="success 0.91")
    bar.close()

The ETA extrapolates the rate since ``start`` (work done in this process over its time), and
with ``time_limit_s`` is capped by the time left on that limit (training's ``max_wall_time_s``).
"""

from __future__ import annotations

import shutil
import sys
import time
from collections.abc import Callable
from typing import TextIO


def format_duration(seconds: float) -> str:
    """Seconds as ``1h02m``, ``3m05s`` or ``42s``; ``?`` when unknown."""
    if seconds != seconds or seconds < 0 or seconds == float("inf"):
        return "?"
    seconds = int(round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    if hours:
        return f"{hours}h{minutes:02d}m"
    if minutes:
        return f"{minutes}m{secs:02d}s"
    return f"{secs}s"


class ProgressBar:
    """Progress of ``total`` units of work, written to ``stream`` (default stderr); ``clock``: seconds."""

    def __init__(self, total: float, label: str, stream: TextIO | None = None, unit: str = "",
                 time_limit_s: float | None = None, width: int = 20, clock: Callable[[], float] = time.perf_counter):
        if total <= 0:
            raise ValueError(f"ProgressBar total must be positive, got {total}")
        self.total = float(total)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.unit = unit
        self.time_limit_s = time_limit_s
        self.width = width
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.clock = clock
        self._t0 = clock()
        self._done0 = 0.0
        self._elapsed0 = 0.0
        self._drawn = False

    def start(self, done: float = 0.0, elapsed_s: float = 0.0) -> None:
        """Begin timing from ``done`` units, ``elapsed_s`` of the time limit already used (a resume)."""
        self._t0 = self.clock()
        self._done0, self._elapsed0 = float(done), float(elapsed_s)

    def eta_s(self, done: float, elapsed_s: float | None = None) -> float:
        """Seconds left: the rate since start() extrapolated, capped by the time limit's rest."""
        spent = self.clock() - self._t0
        rate = (done - self._done0) / spent if spent >= 0.5 else 0.0  # (no rate from the first instant)
        eta = (self.total - done) / rate if rate > 0 else float("nan")
        if self.time_limit_s:
            used = elapsed_s if elapsed_s is not None else self._elapsed0 + spent
            left = max(0.0, self.time_limit_s - used)
            eta = left if eta != eta else min(eta, left)
        return max(0.0, eta) if eta == eta else eta

    def line(self, done: float, elapsed_s: float | None = None, detail: str = "") -> str:
        """The text of one update (without the carriage return)."""
        frac = min(1.0, max(0.0, done / self.total))
        filled = int(self.width * frac)
        unit = f" {self.unit}" if self.unit else ""
        amount = f"{_amount(done)}/{_amount(self.total)}{unit}"
        text = (f"{self.label} [{'#' * filled}{'-' * (self.width - filled)}] {100 * frac:5.1f}% {amount} "
                f"ETA {format_duration(self.eta_s(done, elapsed_s))}")
        return f"{text} | {detail}" if detail else text

    def update(self, done: float, elapsed_s: float | None = None, detail: str = "") -> None:
        """Report ``done`` units (absolute, not an increment); ``elapsed_s``: time-limit time used."""
        if self.tty:
            columns = shutil.get_terminal_size((120, 20)).columns
            above = ("\r" + detail.ljust(columns - 1) + "\n") if detail else ""
            self.stream.write(above + "\r" + self.line(done, elapsed_s)[: columns - 1].ljust(columns - 1))
            self._drawn = True
        else:
            self.stream.write(self.line(done, elapsed_s, detail) + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the redrawn line on a terminal (nothing to do for plain lines)."""
        if self.tty and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False


def _amount(x: float) -> str:
    if x >= 1e6:
        return f"{x / 1e6:.2f}M"
    if x >= 1e4:
        return f"{x / 1e3:.0f}k"
    return f"{x:.0f}"
