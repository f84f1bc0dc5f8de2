"""Progress of long work on stderr: a tqdm bar (count, rate, ETA) on a terminal; elsewhere
(a log, a pipe, CI) a plain line every `EVERY_S` seconds and one at the end, so a log shows
that the work moves without filling up with bar redraws.

    with Progress(total=4451, desc="tracking", unit="frame") as bar:
        bar.update(64)
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Self

EVERY_S = 5.0


class Progress:
    """Counts `total` units of work (None: unknown); thread-safe `update`."""

    def __init__(self, total: int | None, desc: str, unit: str = "frame",
                 enabled: bool = True, stream=None, every_s: float = EVERY_S):
        self.stream = stream or sys.stderr
        self.total, self.desc, self.unit = total, desc, unit
        self.enabled = enabled
        self.every_s = every_s
        self.n = 0
        self._lock = threading.Lock()
        self._t0 = self._last = time.monotonic()
        self._bar = None
        self._tty = enabled and _isatty(self.stream)
        self._said = -1   # the count the last plain line showed

    def _tqdm(self):
        """The bar, made at the first work (no empty bar when everything was cached)."""
        if self._bar is None and self._tty:
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, initial=self.n, desc=self.desc, unit=self.unit,
                             file=self.stream, dynamic_ncols=True, smoothing=0.1)
        return self._bar

    def add_total(self, n: int) -> None:
        """More work found (a clip planned): the total grows by n."""
        if not self.enabled:
            return
        with self._lock:
            self.total = (self.total or 0) + n
            if (bar := self._tqdm()) is not None:
                bar.total = self.total
                bar.refresh()

    def update(self, n: int = 1) -> None:
        if not self.enabled:
            return
        with self._lock:
            self.n += n
            if (bar := self._tqdm()) is not None:
                bar.update(n)
                return
            now = time.monotonic()
            if now - self._last >= self.every_s:
                self._last = now
                self._line(now)

    def _line(self, now: float) -> None:
        self._said = self.n
        el = max(now - self._t0, 1e-9)
        rate = self.n / el
        of = f"/{self.total}" if self.total else ""
        eta = ""
        if self.total and rate > 0 and self.n < self.total:
            eta = f", about {(self.total - self.n) / rate:.0f} s left"
        print(f"{self.desc}: {self.n}{of} {self.unit}s, {el:.0f} s ({rate:.1f} {self.unit}s/s"
              f"{eta})", file=self.stream, flush=True)

    def close(self) -> None:
        if not self.enabled:
            return
        with self._lock:
            if self._bar is not None:
                self._bar.close()
                self._bar = None
            elif self.n and not self._tty and self._said != self.n:
                self._line(time.monotonic())
            self.enabled = False

    def __enter__(self) -> Self:
        return self

    def abandon(self) -> None:
        """Close without the final count (an error's line is then the last word)."""
        self._said = self.n
        self.close()

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is not None:
            self.abandon()
        self.close()


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False
