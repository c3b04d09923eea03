"""A small progress bar on stderr, shown on a terminal only, once work has taken more than a second."""

from __future__ import annotations

import time
from typing import TextIO

SHOW_AFTER_S = 1.0


class ProgressBar:
    def __init__(self, stream: TextIO, label: str, enabled: bool = True, width: int = 30) -> None:
        self.stream, self.label, self.width = stream, label, width
        self.enabled = enabled and stream.isatty() if hasattr(stream, "isatty") else False
        self.started = time.monotonic()
        self.shown = False

    def update(self, fraction: float) -> None:
        if not self.enabled or time.monotonic() - self.started < SHOW_AFTER_S:
            return
        filled = int(self.width * max(0.0, min(1.0, fraction)))
        self.stream.write(f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] {fraction:4.0%}")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
