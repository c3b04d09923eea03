"""The compiled sample decoder gives exactly what orjson and ``decode.column`` give, or gives up."""

from __future__ import annotations

import numpy as np
import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hydrofdi.io import open_recording, reader, write_recording
from hydrofdi.io.fastjson import flat_columns


META = {"preset": "thesis-sim", "sample_rate_hz": "1000"}


def make_samples(n: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(3)
    t = np.arange(n) / 1000.0
    return {"t": t, "u": np.sin(t) + 0.01 * rng.normal(size=n), "x": 0.05 * np.sin(t),
            "v": 0.05 * np.cos(t), "p_a": 2e6 + 1e5 * rng.normal(size=n),
            "p_b": 1.5e6 + 1e5 * rng.normal(size=n), "p_s": 7e6 + 1e3 * rng.normal(size=n)}


def _spans(payloads: list[bytes]):
    ends = np.cumsum([len(p) for p in payloads])
    return b"".join(payloads), ends - [len(p) for p in payloads], ends


def _reference(payloads: list[bytes], keys: list[str]) -> np.ndarray:
    objects = [orjson.loads(p) for p in payloads]
    return np.array([[float(o[k]) for o in objects] for k in keys])


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool((a.view(np.int64) == b.view(np.int64)).all())


def test_random_doubles_over_the_whole_exponent_range_decode_bit_for_bit():
    rng = np.random.default_rng(7)
    n = 50_000
    cols = {k: rng.normal(size=n) * 10.0 ** rng.integers(-300, 300, n) for k in ("a", "b", "c")}
    cols["t"] = np.arange(n) / 1000.0
    cols["i"] = rng.integers(-10**18, 10**18, n).astype(float)  # 17-19 digits as floats
    payloads = [orjson.dumps({k: float(v[i]) for k, v in cols.items()}) for i in range(n)]
    out = flat_columns(*_spans(payloads), list(cols))
    assert out is not None
    assert _same_bits(out, _reference(payloads, list(cols)))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=1, max_size=20))
def test_any_finite_double_decodes_as_orjson_parses_it(values):
    payloads = [orjson.dumps({"t": v, "u": -v}) for v in values]
    out = flat_columns(*_spans(payloads), ["t", "u"])
    assert out is not None and _same_bits(out, _reference(payloads, ["t", "u"]))


@settings(max_examples=300, deadline=None)
@given(st.from_regex(r"-?(0|[1-9][0-9]{0,25})(\.[0-9]{1,25})?([eE][-+]?[0-9]{1,3})?", fullmatch=True))
def test_any_json_number_text_decodes_as_orjson_parses_it(text):
    payload = b'{"t":' + text.encode() + b"}"
    try:
        expected = float(orjson.loads(payload)["t"])
    except (orjson.JSONDecodeError, OverflowError):
        expected = None
    out = flat_columns(*_spans([payload]), ["t"])
    if expected is None or not np.isfinite(expected):
        assert out is None
    else:
        assert out is not None and _same_bits(out, np.array([[expected]]))


@pytest.mark.parametrize("text", [
    b'{"t":1,"a":-0,"b":12345678901234567,"c":1E5,"d":0.1e-3}',
    b' { "t" : 2.5 ,\n"a": 1e-400, "b":2.2250738585072011e-308, "c":4.9e-324 ,"d":1234567890123456789012}\t',
    b'{"t":9007199254740993,"a":-9223372036854775807,"b":0.30000000000000004,"c":-0.0,"d":1.7976931348623157e308}',
    b'{"z":1,"t":0,"a":1,"b":2,"c":3,"d":4,"e":5e5}',
])
def test_integers_whitespace_extra_keys_and_edge_numbers_match(text):
    keys = ["t", "a", "b", "c", "d"]
    out = flat_columns(*_spans([text]), keys)
    assert out is not None and _same_bits(out, _reference([text], keys))


@pytest.mark.parametrize("text", [
    b'{"t":1,"a":NaN}', b'{"t":1,"a":"1"}', b'{"t":1,"a":null}', b'{"t":1,"a":[1]}', b'{"t":1}',
    b'{"t":1,"a":1,"a":2}', b'{"t":1,"a":1}x', b'{"t":1,"a":01}', b'{"t":1,"a":1.}',
    b'{"t":1,"a":1e400}', b'{"t\\u0031":1,"a":1}', b'{"t":1,"a":1,"z":{"q":1}}', b'{"t":1,"a":-}',
    b'{"t":1,"a":2,}', b"", b"[1,2]", b'{"t":1,"a":2', b'{"t":1,"a":true}', b'{"t":1,"\xc3\xa9":2,"a":1}',
])
def test_anything_but_a_flat_object_of_numbers_holding_every_key_gives_up(text):
    assert flat_columns(*_spans([b'{"t":0,"a":0}', text]), ["t", "a"]) is None


def _read(path, compiled: bool, monkeypatch) -> tuple[dict, object]:
    with monkeypatch.context() as patch:
        if not compiled:
            patch.setattr(reader, "_flat_fields", lambda plan: None)
        rec = open_recording(path)
        return rec.read_all(), rec


@pytest.mark.parametrize("chunk_size", [4096, 1 << 20])
def test_the_reader_gives_the_same_arrays_and_counts_with_and_without_the_compiled_path(
        tmp_path, monkeypatch, chunk_size):
    samples = make_samples(30_000)
    samples["p_a"][[5, 17_000]] = np.nan  # written as null: counted and dropped on both paths
    path = tmp_path / "r.mcap"
    write_recording(path, samples, META, faults=[{"t": 12.0, "kind": "cross-port-leak", "value": 1e-11}],
                    chunk_size=chunk_size)
    fast, fast_rec = _read(path, True, monkeypatch)
    slow, slow_rec = _read(path, False, monkeypatch)
    assert list(fast) == list(slow)
    for key in fast:
        assert _same_bits(fast[key], slow[key]), key
    assert fast_rec.dropped == slow_rec.dropped and fast_rec.dropped["nan"] == 2
    assert fast_rec.warnings == slow_rec.warnings


def test_message_by_message_reading_still_agrees(tmp_path, monkeypatch):
    path = tmp_path / "r.mcap"
    write_recording(path, make_samples(3000), META, chunk_size=4096)
    fast, _ = _read(path, True, monkeypatch)
    plain = open_recording(path, fast=False).read_all()
    for key in fast:
        assert _same_bits(fast[key], plain[key]), key
