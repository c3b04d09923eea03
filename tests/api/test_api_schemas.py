"""The OpenAPI document describes every REST answer, and the live answers fit it.

The answers are read from the real server while its stream runs (and after it
went to fault, so the state and the events carry a diagnosis), and checked
against the schemas ``/openapi.json`` publishes, with a small checker of
JSON Schema's types, ``$ref``, ``anyOf``, ``items`` and ``required``.
"""

from __future__ import annotations

import time

import httpx

JSON_TYPES = {"object": dict, "array": list, "string": str, "integer": int, "boolean": bool, "null": type(None)}


def _resolve(schema: dict, doc: dict) -> dict:
    while "$ref" in schema:
        schema = doc["components"]["schemas"][schema["$ref"].rsplit("/", 1)[1]]
    return schema


def fits(value, schema: dict, doc: dict, where: str = "answer") -> list[str]:
    """What in ``value`` does not fit ``schema`` (empty: it fits)."""
    schema = _resolve(schema, doc)
    if "anyOf" in schema:
        tries = [fits(value, s, doc, where) for s in schema["anyOf"]]
        return [] if any(not t for t in tries) else min(tries, key=len)
    kind = schema.get("type")
    if kind == "number":
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    elif kind == "integer":
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = kind is None or isinstance(value, JSON_TYPES[kind])
    if not ok:
        return [f"{where}: {value!r} is not {kind}"]
    problems = []
    if isinstance(value, dict):
        problems += [f"{where}: no {key}" for key in schema.get("required", []) if key not in value]
        for key, sub in schema.get("properties", {}).items():
            if key in value:
                problems += fits(value[key], sub, doc, f"{where}.{key}")
        extra = schema.get("additionalProperties")
        if isinstance(extra, dict) and not schema.get("properties"):
            for key, item in value.items():
                problems += fits(item, extra, doc, f"{where}.{key}")
    if isinstance(value, list) and "items" in schema:
        for i, item in enumerate(value):
            problems += fits(item, schema["items"], doc, f"{where}[{i}]")
    return problems


def _answer_schema(doc: dict, path: str, method: str = "get") -> dict:
    responses = doc["paths"][path][method]["responses"]
    ok = next(code for code in responses if code.startswith("2"))
    return responses[ok]["content"]["application/json"]["schema"]


def _properties(doc: dict, schema: dict) -> dict:
    return _resolve(schema, doc).get("properties", {})


def test_openapi_documents_the_state_the_diagnosis_the_events_and_the_streams(client: httpx.Client):
    doc = client.get("/openapi.json").json()
    state = _properties(doc, _answer_schema(doc, "/api/streams/{stream_id}/state"))
    assert {"state", "since_t_s", "detector", "channel", "diagnosis", "dropped"} <= set(state), state
    diagnosis = _properties(doc, next(s for s in state["diagnosis"]["anyOf"] if "$ref" in s))
    assert {"fault", "summary", "interval", "candidates", "others"} <= set(diagnosis), diagnosis
    others = diagnosis["others"]["items"]
    assert _resolve(others, doc) is _resolve(next(s for s in state["diagnosis"]["anyOf"] if "$ref" in s), doc)
    event = _properties(doc, _answer_schema(doc, "/api/streams/{stream_id}/events")["items"])
    assert {"type", "t_s", "sample", "channel", "diagnosis"} <= set(event), event
    stream = _properties(doc, _answer_schema(doc, "/api/streams")["items"])
    assert {"id", "source", "preset", "sample_rate_hz", "state", "viewers"} <= set(stream), stream
    vocabulary = _properties(doc, _answer_schema(doc, "/api/vocabulary"))
    assert {"detectors", "frame_keys", "thesis_chart"} <= set(vocabulary), vocabulary


def test_live_answers_fit_their_schemas_and_keep_their_fields(client: httpx.Client):
    doc = client.get("/openapi.json").json()
    stream_id = client.get("/api/streams").json()[0]["id"]
    deadline = time.monotonic() + 90
    while client.get(f"/api/streams/{stream_id}/state").json()["state"] != "fault":  # a diagnosis to check
        assert time.monotonic() < deadline, "the short demo never went to fault"
        time.sleep(0.5)
    paths = ["/api/health", "/api/vocabulary", "/api/detectors", "/api/scenarios", "/api/streams",
             f"/api/streams/{stream_id}/state", f"/api/streams/{stream_id}/events", "/api/analyses"]
    for path in paths:
        answer = client.get(path).json()
        template = path.replace(stream_id, "{stream_id}")
        problems = fits(answer, _answer_schema(doc, template), doc, path)
        assert not problems, problems
    state = client.get(f"/api/streams/{stream_id}/state").json()
    # the answer as built: nothing documented is added as null, nothing is trimmed
    assert set(state) == {"state", "since_t_s", "detector", "statistic", "threshold", "channel", "diagnosis",
                          "last_t_s", "samples", "dropped", "error", "calibration_note"}, sorted(state)
    assert state["diagnosis"] and "summary" in state["diagnosis"] and state["diagnosis"]["candidates"]
    events = client.get(f"/api/streams/{stream_id}/events").json()
    detected = [e for e in events if e["type"] == "fault-detected"]
    assert detected and set(detected[0]) >= {"t_s", "sample", "channel", "diagnosis"}, events
