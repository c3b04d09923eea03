"""Decode runs of JSON message payloads into float64 columns.

Fast path (measured on 600 000 rig samples: ~0.45 s, against ~9 s for
``json.loads`` per message through ``mcap``'s reader): join the payloads of a
chunk with commas into one JSON array, parse it with one ``orjson.loads``,
then pull each field out with ``np.fromiter(map(itemgetter(key), objects))``.
Stripping the keys to parse bare numbers (``bytes.replace`` then
``np.fromstring`` or ``orjson`` on lists) was measured slower (1.4-1.9 s).

General path: one message at a time with ``orjson``, then ``json`` (which
accepts the ``NaN``/``Infinity`` literals some writers emit), with an error
naming the message when a payload is not a JSON object. The fast path falls
back to it whenever the joined array does not parse into one object per
payload, so both give the same columns.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from operator import itemgetter

import numpy as np
import orjson


class PayloadError(ValueError):
    """A payload is not a JSON object; ``index`` counts messages of the run from 0."""

    def __init__(self, index: int, problem: str) -> None:
        self.index = index
        super().__init__(problem)


def decode_objects(payloads: Sequence[memoryview | bytes], fast: bool = True) -> list[dict]:
    """Parse each payload to a dict; raises ``PayloadError`` for the first bad one."""
    if fast and payloads:
        try:
            objects = orjson.loads(b"[" + b",".join(payloads) + b"]")
        except orjson.JSONDecodeError:
            objects = None
        if (objects is not None and len(objects) == len(payloads)
                and set(map(type, objects)) == {dict}):
            return objects
    return [decode_one(p, i) for i, p in enumerate(payloads)]


def decode_one(payload: memoryview | bytes, index: int) -> dict:
    """One message payload as a JSON object; :class:`PayloadError` names message ``index``
    and says what is wrong when it is not valid JSON or not an object."""
    raw = bytes(payload)
    try:
        obj = orjson.loads(raw)
    except orjson.JSONDecodeError:
        try:
            obj = json.loads(raw)
        except ValueError as error:
            head = raw[:60].decode("utf-8", "replace")
            raise PayloadError(index, f"is not valid JSON ({error}); it starts {head!r}") from None
    if type(obj) is not dict:
        raise PayloadError(index, f"is a JSON {type(obj).__name__}, not an object; hydrofdi "
                           'expects one JSON object per message, like {"t": 0.0, "u": 1.5}')
    return obj


def column(objects: list[dict], path: tuple[str, ...], fast: bool = True
           ) -> tuple[np.ndarray, np.ndarray]:
    """Values at ``path`` (float64) and a mask of objects lacking it.

    ``null``, strings, lists and objects become NaN but are not "missing";
    the caller counts them as bad values.
    """
    n = len(objects)
    if fast:
        get = itemgetter(path[0]) if len(path) == 1 else _nested(path)
        try:
            return np.fromiter(map(get, objects), np.float64, count=n), np.zeros(n, bool)
        except (KeyError, TypeError, ValueError, IndexError):
            pass
    values = np.empty(n, np.float64)
    missing = np.zeros(n, bool)
    for i, obj in enumerate(objects):
        for key in path:
            if type(obj) is not dict or key not in obj:
                missing[i], obj = True, None
                break
            obj = obj[key]
        values[i] = obj if type(obj) in (float, int) else np.nan
    return values, missing


def _nested(path: tuple[str, ...]):
    def get(obj: dict) -> object:
        for key in path:
            obj = obj[key]
        return obj
    return get


def leaf_paths(obj: object, prefix: str = "", limit: int = 12) -> list[str]:
    """Dotted paths of the numeric leaves of a decoded message (for error messages)."""
    out: list[str] = []
    if isinstance(obj, dict):
        for key, value in obj.items():
            if len(out) >= limit:
                out.append("...")
                break
            name = f"{prefix}.{key}" if prefix else str(key)
            if isinstance(value, dict):
                out += leaf_paths(value, name, limit - len(out))
            else:
                out.append(name)
    return out[:limit + 1]
