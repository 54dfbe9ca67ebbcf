"""Progress of a batch on stderr: done / total, rate, time to go.

On a terminal one line redrawn in place; otherwise (a log, CI) a line at each tenth of the
work and at least every `LOG_PERIOD_S`, and always the last.
"""

import sys
import time
from typing import TextIO


LOG_PERIOD_S = 10.0


def _duration(seconds: float) -> str:
    if seconds != seconds or seconds == float('inf'):
        return '?'
    seconds = round(seconds)
    if seconds < 60:
        return f'{seconds} s'
    if seconds < 3600:
        return f'{seconds // 60} min {seconds % 60:02d} s'
    return f'{seconds // 3600} h {seconds // 60 % 60:02d} min'


class Progress:
    """Counts finished work and says so on `stream` (stderr by default)."""

    def __init__(self, label: str, total: int, unit: str, *, stream: TextIO | None = None) -> None:
        self.label, self.total, self.unit = label, total, unit
        self.done = 0
        self._stream = stream or sys.stderr
        self._tty = self._stream.isatty()
        self._start = time.monotonic()
        self._last_line = self._start
        self._next_tenth = 1

    def line(self) -> str:
        """Return the progress as one line of text."""
        elapsed = time.monotonic() - self._start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float('inf')
        return f'{self.label}: {self.done}/{self.total} {self.unit}, {rate:.1f}/s, ' + (
            f'{_duration(elapsed)} in all' if self.done >= self.total else f'ETA {_duration(left)}'
        )

    def update(self, count: int = 1) -> None:
        """Count `count` more finished; say so when due."""
        self.done += count
        now = time.monotonic()
        finished = self.done >= self.total
        if self._tty:
            self._stream.write('\r' + self.line() + ('\n' if finished else ''))
        elif (
            finished
            or now - self._last_line >= LOG_PERIOD_S
            or self.done * 10 >= self._next_tenth * self.total
        ):
            self._stream.write(self.line() + '\n')
            self._last_line = now
            while self._next_tenth * self.total <= self.done * 10:
                self._next_tenth += 1
        self._stream.flush()
