"""A small progress bar for long work (replay, experiment, Allan on long files).

Prints to stderr, at most a few times a second: done/total, rate and time left (done and
rate alone where the total is not known). Silent when ``quiet``; when stderr is not a terminal,
one line every 10 % (every :data:`UNKNOWN_TOTAL_EVERY_S` where the total is not known).
"""

from __future__ import annotations

import sys
import time

UNKNOWN_TOTAL_EVERY_S = 10.0


class Progress:
    def __init__(self, total: float, unit: str = "samples", label: str = "", quiet: bool = False):
        self.total = float(total) if total else 0.0
        self.unit, self.label, self.quiet = unit, label, quiet
        self.done = 0.0
        self.t0 = time.monotonic()
        self._last = 0.0
        self._tty = sys.stderr.isatty()
        self._decile = -1

    def update(self, k: float = 1) -> None:
        self.done += k
        if self.quiet:
            return
        now = time.monotonic()
        if not self.total:
            self._unknown_total(now)
            return
        frac = self.done / self.total
        if self._tty:
            if now - self._last < 0.25 and frac < 1:
                return
        else:
            decile = int(frac * 10)
            if decile == self._decile:
                return
            self._decile = decile
        self._last = now
        rate = self.done / max(now - self.t0, 1e-9)
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        bar = "#" * int(30 * min(frac, 1)) + "-" * (30 - int(30 * min(frac, 1)))
        self._write(f"{self.label} [{bar}] {100 * frac:5.1f}% {self.done:,.0f}/{self.total:,.0f} "
                    f"{self.unit}, {rate:,.0f} {self.unit}/s, {left:,.0f} s left")

    def _unknown_total(self, now: float) -> None:
        """No bar, share or time left: how much so far and how fast."""
        if now - self._last < (0.25 if self._tty else UNKNOWN_TOTAL_EVERY_S):
            return
        self._last = now
        rate = self.done / max(now - self.t0, 1e-9)
        self._write(f"{self.label}: {self.done:,.0f} {self.unit} so far (total not known), "
                    f"{rate:,.0f} {self.unit}/s")

    def _write(self, line: str) -> None:
        sys.stderr.write(("\r" + line) if self._tty else (line + "\n"))
        sys.stderr.flush()

    def close(self) -> float:
        """Finish the line; return the elapsed time, s."""
        elapsed = time.monotonic() - self.t0
        if not self.quiet:
            if self._tty:
                sys.stderr.write("\n")
            sys.stderr.write(f"{self.label} done: {self.done:,.0f} {self.unit} in {elapsed:.1f} s\n")
        return elapsed
