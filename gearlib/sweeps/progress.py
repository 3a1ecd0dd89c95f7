"""The progress line of a sweep: runs done and failed, throughput and the time left."""
from __future__ import annotations

import sys
import time


class Progress:
    """Counts rows as they arrive and writes a line to ``stream`` (unless ``quiet``): rewritten
    in place on a terminal, otherwise at most every ``every`` seconds (and at the end)."""

    def __init__(self, total, done=0, failed=0, stream=None, every=10.0, quiet=False):
        self.total, self.done, self.failed = total, done, failed
        self.quiet = quiet
        self.start_done = done
        self.stream = stream or sys.stderr
        self.every = every
        self.t0 = self.last = time.perf_counter()
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def update(self, rows):
        self.done += len(rows)
        self.failed += sum(r["status"] != "ok" for r in rows)
        now = time.perf_counter()
        if self.quiet:
            return
        if self.tty or now - self.last >= self.every or self.done == self.total:
            self.last = now
            end = "\r" if self.tty and self.done < self.total else "\n"
            self.stream.write(self.line() + end)
            self.stream.flush()

    def line(self):
        elapsed = time.perf_counter() - self.t0
        made = self.done - self.start_done
        rate = made / elapsed if elapsed > 0 else 0.0
        text = f"sweep: {self.done}/{self.total} runs, {self.failed} failed"
        if made and self.done < self.total:
            text += f", {rate:.3g} runs/s, about {_duration((self.total - self.done) / rate)} left"
        elif made:
            text += f", {rate:.3g} runs/s, {_duration(elapsed)}"
        return text.ljust(72)


def _duration(s):
    if s < 90:
        return f"{s:.0f} s"
    if s < 5400:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"
