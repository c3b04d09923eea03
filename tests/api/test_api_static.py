"""Docs, Plotly and the page are served by the server itself, with no CDN."""

from __future__ import annotations

import re

import httpx
from server_process import REPO, Server

URL = re.compile(r"""(?:src|href|url)\s*[=:]\s*["']([^"']+)["']""")


def test_docs_are_self_hosted(client: httpx.Client, server: Server) -> None:
    docs = client.get("/docs")
    assert docs.status_code == 200 and "SwaggerUIBundle" in docs.text
    for absolute in re.findall(r"https?://[^\s\"'<>)]+", docs.text):
        assert absolute.startswith(server.url), f"/docs points outside the server: {absolute}"
    assets = URL.findall(docs.text)
    assert len(assets) >= 3, assets
    for asset in assets:
        assert client.get(asset).status_code == 200, asset
    assert '"validatorUrl": null' in docs.text, "no badge fetched from validator.swagger.io"
    assert client.get("/redoc").status_code == 404
    spec = client.get("/openapi.json").json()
    assert {"/api/streams", "/api/analyses", "/api/analyses/{job_id}/traces"} <= set(spec["paths"])


def test_plotly_and_page(client: httpx.Client) -> None:
    plotly = client.get("/vendor/plotly.min.js")
    assert plotly.status_code == 200 and len(plotly.content) > 1_000_000
    assert plotly.headers["content-type"].startswith("text/javascript") and b"plotly" in plotly.content[:2000].lower()
    page = client.get("/")
    if (REPO / "web" / "index.html").is_file():
        assert page.status_code == 200 and page.text == (REPO / "web" / "index.html").read_text()
    assert client.get("/api/nope").status_code == 404
