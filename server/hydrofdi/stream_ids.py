"""What a stream's (and so a rig's) id may be: one rule for the server, its uploads and the CLI.

    check_stream_id("rig-3")   # "rig-3"; ParameterError saying what is allowed otherwise
"""

from __future__ import annotations

import re

from hydrofdi.errors import ParameterError

STREAM_ID = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}")
STREAM_ID_RULE = ("1 to 64 characters, each a letter A-Z or a-z, a digit, '_', '.' or '-', "
                  "not starting with '.' (so never '.' or '..', nor a hidden file's name)")


def check_stream_id(value: object) -> str:
    """``value`` if it is an allowed stream id; ParameterError saying what is allowed otherwise."""
    if not isinstance(value, str) or not STREAM_ID.fullmatch(value):
        raise ParameterError("stream_id", value, STREAM_ID_RULE)
    return value
