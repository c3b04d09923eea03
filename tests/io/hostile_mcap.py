"""Writers of hostile MCAP files: decode bombs and files of many channels and empty chunks.

Each function writes ``path`` and returns it; sizes are parameters, so the tests can make
the cases that must be refused and the largest ones that must still be read::

    zeros(path, chunks=10, mib=255)     # zstd chunks of zeros: records of opcode 0
    plain(path, mib=250)                # identical samples in one chunk, no Message Index
    nested(path, mib=250, depth=900)    # samples each with a field nested ``depth`` deep
    many_channels(path, 65_535, 20_000) # channels declared, empty chunks, then the samples
"""

from __future__ import annotations

import json

import numpy as np

from hydrofdi.io import records as rec


def _frame(parts: list[bytes], channels: list[bytes] | None = None) -> bytes:
    declared = channels if channels is not None else [rec.channel(1, 1, "/rig/sample", "json")]
    return b"".join([rec.MAGIC, rec.header("", "test"),
                     rec.schema(1, "hydrofdi.RigSample", "jsonschema", b'{"type": "object"}'),
                     *declared, *parts, rec.record(rec.DATA_END, bytes(4)), rec.MAGIC])


def message(i: int, payload: bytes, channel_id: int = 1) -> bytes:
    """A Message record of ``payload`` (log time ``i`` ms)."""
    return rec.MESSAGE_HEAD.pack(rec.MESSAGE, 22 + len(payload), channel_id, i, i * 10**6, i * 10**6) + payload


def _one_chunk(path, body: bytes, compression: str = "zstd"):
    path.write_bytes(_frame([rec.chunk(0, 10**9, body, rec.compress(body, compression), compression)]))
    return path


def zeros(path, chunks: int = 1, mib: float = 255):
    """``chunks`` zstd chunks of ``mib`` MiB of zeros each."""
    body = bytes(int(mib * (1 << 20)))
    one = rec.chunk(0, 0, body, rec.compress(body, "zstd"), "zstd")
    path.write_bytes(_frame([one] * chunks))
    return path


def plain(path, mib: float = 250, compression: str = "zstd", varied: bool = False):
    """One chunk of ``mib`` MiB of samples, no Message Index; ``varied``: each sample its own
    numbers (compresses like a real recording), else one sample repeated."""
    size = int(mib * (1 << 20))
    if not varied:
        one = message(1, json.dumps({"t": 1.0, "u": 0.1, "x": 0.01, "v": 0.0}).encode())
        return _one_chunk(path, one * (size // len(one)), compression)
    rng, parts, held, i = np.random.default_rng(1), [], 0, 0
    while held < size:
        values = rng.normal(size=(4096, 3)).tolist()
        block = b"".join(message(i + k, json.dumps({"t": (i + k) / 1e3, "u": u, "x": x, "v": v}).encode())
                         for k, (u, x, v) in enumerate(values))
        parts.append(block)
        held, i = held + len(block), i + 4096
    return _one_chunk(path, b"".join(parts), compression)


def nested(path, mib: float = 250, depth: int = 900):
    """One chunk of ``mib`` MiB of samples each with a field ``d`` nested ``depth`` deep."""
    payload = b'{"t":1.0,"u":0.1,"x":0.01,"d":' + b'{"a":' * depth + b"1" + b"}" * depth + b"}"
    one = message(1, payload)
    return _one_chunk(path, one * (int(mib * (1 << 20)) // len(one)))


def many_channels(path, channels: int, empty_chunks: int, samples: int = 2000,
                  sample_first: bool = True, with_samples: bool = True):
    """``channels`` channels declared (``/rig/sample`` the first or the last, or none without
    ``with_samples``), ``empty_chunks`` empty zstd chunks, then one chunk of ``samples``."""
    ids = list(range(1, channels + 1))
    sample_id = ids[0] if sample_first else ids[-1]
    topics = {cid: f"/other/{cid}" for cid in ids}
    if with_samples:
        topics[sample_id] = "/rig/sample"
    empty = rec.chunk(0, 0, b"", rec.compress(b"", "zstd"), "zstd")
    body = b"".join(message(i, json.dumps({"t": i / 1e3, "u": 0.1, "x": 0.01, "v": 0.0}).encode(), sample_id)
                    for i in range(samples))
    last = rec.chunk(0, samples * 10**6, body, rec.compress(body, "zstd"), "zstd")
    path.write_bytes(_frame([empty] * empty_chunks + [last],
                            [rec.channel(cid, 1, topics[cid], "json") for cid in ids]))
    return path
