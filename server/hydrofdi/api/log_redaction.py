"""Secrets never reach the server's log: tokens in URLs and passwords in broker URLs.

uvicorn's access log writes every request line, query string included, and a
rig's ingest socket carries its token as ``?token=...``; a broker URL may carry
``user:password@``. :class:`RedactSecrets` is a logging filter that rewrites
each record's message before any handler formats it, and :func:`log_config` is
uvicorn's own logging configuration with that filter on every handler (the
root logger included, so hydrofdi's own warnings pass through it too):

    uvicorn.run(app, log_config=log_config())

>>> redact("GET /ws/ingest/rig?token=s3cret&x=1 mqtt://me:pw@broker:1883")
'GET /ws/ingest/rig?token=***&x=1 mqtt://me:***@broker:1883'
"""

from __future__ import annotations

import copy
import logging
import re
from typing import Any

from uvicorn.config import LOGGING_CONFIG

_SECRETS = (
    (re.compile(r"([?&](?:token|access_token|api_token)=)[^&\s\"']*", re.IGNORECASE), r"\1***"),
    (re.compile(r"(\b[a-z][a-z0-9+.-]*://[^/\s:@]+:)[^@\s/]+@", re.IGNORECASE), r"\1***@"),
    (re.compile(r"(authorization:\s*bearer\s+)\S+", re.IGNORECASE), r"\1***"),
)


def redact(text: str) -> str:
    """``text`` with every token and password it carries replaced by ``***``."""
    for pattern, replacement in _SECRETS:
        text = pattern.sub(replacement, text)
    return text


class RedactSecrets(logging.Filter):
    """Rewrites a record's message and its text arguments with :func:`redact` (it never drops a
    record). The arguments keep their places: uvicorn's access formatter unpacks them."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = redact(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(redact(a) if isinstance(a, str) else a for a in record.args)
        elif isinstance(record.args, dict):
            record.args = {k: redact(a) if isinstance(a, str) else a for k, a in record.args.items()}
        return True


def log_config() -> dict[str, Any]:
    """uvicorn's default logging configuration with :class:`RedactSecrets` on every handler."""
    config = copy.deepcopy(LOGGING_CONFIG)
    config.setdefault("filters", {})["redact_secrets"] = {"()": RedactSecrets}
    for handler in config["handlers"].values():
        handler.setdefault("filters", []).append("redact_secrets")
    config["root"] = {"handlers": ["default"], "level": "WARNING"}
    return config
