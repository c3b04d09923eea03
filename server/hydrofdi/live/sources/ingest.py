"""A rig that pushes its samples: the WebSocket ingest source (``/ws/ingest/{id}``).

The socket hands each message to :meth:`Stream.accept
<hydrofdi.live.stream.Stream.accept>`, which validates it at once (the ack)
and keeps the accepted samples; :meth:`IngestSource.run` processes what was
accepted once a frame tick. Coalescing costs one monitor call per tick
instead of one per message (a sample at a time at 1 kHz: ~0.2 ms each).

The stream id is the one the rig chose (``exact_id``); the first message may
be a hello naming the preset and rate, which later connections must repeat
or leave out.
"""

from __future__ import annotations

import asyncio
from typing import TYPE_CHECKING

import orjson

from hydrofdi.errors import ParameterError
from hydrofdi.live.sources.base import SourceInfo
from hydrofdi.live.sources.pacing import TICK_S
from hydrofdi.model.params import MAX_SAMPLE_RATE_HZ, PRESETS, Params, preset

if TYPE_CHECKING:
    from hydrofdi.live.stream import Stream

LABEL = "ingest"
DEFAULT_PRESET = "thesis-sim"


def decode_payload(data: str | bytes) -> dict | str:
    """The JSON object of one message (a sample, a batch or a hello), or why it is not one.

    The WebSocket ingest and MQTT read their payloads with this one rule.
    """
    try:
        value = orjson.loads(data or b"")
    except orjson.JSONDecodeError as error:
        return f"not JSON: {error}"
    if not isinstance(value, dict):
        return "send a JSON object: a sample, a batch or a hello"
    return value


def hello_problem(hello: dict) -> str | None:
    """Why a hello is malformed (the sender is told, the connection kept), or None."""
    name, rate = hello.get("preset"), hello.get("sample_rate_hz")
    if name is not None and not isinstance(name, str):
        return f"preset={name!r} is not allowed: a preset name, one of {', '.join(PRESETS)}"
    if rate is not None and (isinstance(rate, bool) or not isinstance(rate, (int, float))):
        return f"sample_rate_hz={rate!r} is not allowed: a number of Hz"
    return None


def check_preset(value: object) -> str:
    """``value`` as a preset name (ParameterError naming the presets otherwise)."""
    if not isinstance(value, str) or value not in PRESETS:
        raise ParameterError("preset", value, f"one of {', '.join(PRESETS)}")
    return value


def check_rate(value: object) -> float:
    """``value`` as a sample rate in Hz (ParameterError saying the range otherwise)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= MAX_SAMPLE_RATE_HZ:
        raise ParameterError("sample_rate_hz", value, f"a number of Hz, 0 < rate <= {MAX_SAMPLE_RATE_HZ:g}")
    return float(value)


class IngestSource:
    """The pushed stream ``stream_id`` with ``preset_name`` (default thesis-sim) at ``sample_rate_hz``."""

    def __init__(self, stream_id: str, preset_name: object = None, sample_rate_hz: object = None) -> None:
        self.stream_id = stream_id
        params = preset(check_preset(preset_name) if preset_name is not None else DEFAULT_PRESET)
        if sample_rate_hz is not None:
            params = params.replace(sample_rate_hz=check_rate(sample_rate_hz))
        self.params: Params = params

    async def open(self) -> SourceInfo:
        return SourceInfo(self.stream_id, LABEL, self.params, None, exact_id=True)

    async def run(self, stream: Stream, period_s: float = TICK_S) -> None:
        """Process what was accepted, once a frame tick: every ``period_s`` on the clock, or at
        once after a tick that took longer. (Waiting ``period_s`` after each tick made the
        period 40 ms plus the tick, 80-110 ms with the monitor in a busy host process.)"""
        loop = asyncio.get_running_loop()
        due = loop.time()
        while True:
            due = max(due + period_s, loop.time())
            await asyncio.sleep(due - loop.time())
            await stream.tick()


def check_same(params: Params, preset_name: object, sample_rate_hz: object) -> None:
    """A later hello must agree with the stream's preset and rate (ParameterError otherwise)."""
    if preset_name is not None and check_preset(preset_name) != params.name:
        raise ParameterError("preset", preset_name, f"{params.name}, the preset this stream was started with")
    if sample_rate_hz is not None and check_rate(sample_rate_hz) != params.sample_rate_hz:
        raise ParameterError("sample_rate_hz", sample_rate_hz,
                             f"{params.sample_rate_hz:g}, the rate this stream was started with")
