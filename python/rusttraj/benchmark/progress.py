"""A small progress bar with ETA on stderr (redrawn in place on a terminal, one line per
finished run otherwise, e.g. in CI logs)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return (
        f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"
    )


class Progress:
    """`update(label)` after each finished run; ETA from the mean time per run so far."""

    def __init__(self, total: int, stream: TextIO | None = None, width: int = 28) -> None:
        self.total = total
        self.done = 0
        self.failed = 0
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.start = time.perf_counter()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def line(self, label: str = "") -> str:
        """The current bar as text."""
        elapsed = time.perf_counter() - self.start
        frac = self.done / self.total if self.total else 1.0
        fill = int(round(self.width * frac))
        eta = elapsed / self.done * (self.total - self.done) if self.done else float("nan")
        eta_text = _clock(eta) if self.done else "?"
        bar = "#" * fill + "." * (self.width - fill)
        fails = f", {self.failed} failed" if self.failed else ""
        return (
            f"[{bar}] {self.done}/{self.total}{fails} "
            f"elapsed {_clock(elapsed)} ETA {eta_text}  {label}"
        )

    def update(self, label: str = "", failed: bool = False) -> None:
        """Counts one finished run and redraws."""
        self.done += 1
        self.failed += int(failed)
        text = self.line(label)
        if self.tty:
            self.stream.write("\r" + text[:150].ljust(150))
            if self.done == self.total:
                self.stream.write("\n")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
