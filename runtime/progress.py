"""A small progress bar for long loops (stderr; redraws in place on a terminal, prints every few percent otherwise)."""

from __future__ import annotations

import sys
import time


class Progress:
    """``with Progress(total, "pairs") as bar: ... bar.update(1, note="12 feasible")``."""

    def __init__(self, total: int, unit: str = "items", stream=None, min_interval: float = 0.2):
        self.total = max(int(total), 0)
        self.unit = unit
        self.stream = stream or sys.stderr
        self.done = 0
        self.t0 = time.perf_counter()
        self.note = ""
        self._last = 0.0
        self._last_pct = -1
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.min_interval = min_interval

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self._draw(final=True)
        if self._tty:
            self.stream.write("\n")
        self.stream.flush()

    def update(self, n: int = 1, note: str | None = None) -> None:
        self.done += n
        if note is not None:
            self.note = note
        now = time.perf_counter()
        if now - self._last >= self.min_interval or self.done >= self.total:
            self._draw()
            self._last = now

    def line(self) -> str:
        elapsed = time.perf_counter() - self.t0
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("nan")
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(24 * frac) + "-" * (24 - int(24 * frac))
        eta = f"{left:5.0f} s" if left == left else "    ? s"
        return (f"[{bar}] {self.done}/{self.total} {self.unit} {rate:6.1f}/s  elapsed {elapsed:5.0f} s  ETA {eta}"
                + (f"  {self.note}" if self.note else ""))

    def _draw(self, final: bool = False) -> None:
        if self._tty:
            self.stream.write("\r" + self.line())
        else:
            pct = int(100 * self.done / self.total) if self.total else 100
            if (final and pct != self._last_pct) or pct >= self._last_pct + 5:
                self.stream.write(self.line() + "\n")
                self._last_pct = pct
        self.stream.flush()
