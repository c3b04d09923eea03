"""What the live tests share: a viewer that keeps every message, and a batch of rig samples."""

from __future__ import annotations

import numpy as np
import orjson


class ListViewer:
    """A stream viewer (``live.stream.Viewer``) that keeps every offered message, decoded."""

    def __init__(self) -> None:
        self.messages: list[dict] = []

    def offer(self, text: str, droppable: bool = True) -> None:
        self.messages.append(orjson.loads(text))

    def end(self) -> None:
        pass


def batch(t0: float, n: int, dt: float = 0.005) -> dict:
    """``n`` samples from ``t0`` at ``dt``: a small command and a slowly moving piston."""
    t = t0 + dt * np.arange(n)
    return {"t": t.tolist(), "u": [0.1] * n, "x": (0.3 + 1e-4 * np.arange(n)).tolist()}
