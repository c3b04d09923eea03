"""Stream a multipart upload to disk without holding it in memory.

The body is parsed as it arrives (python-multipart's push parser): the
``file`` part goes straight to ``dest`` and is checked against the MCAP magic
as soon as its first 8 bytes are in (400 otherwise); more than ``limit``
bytes answers 413, and every chunk of the file is charged to the caller's
disk budget (``charge``, which raises when the disk kept for analyses is
full). Short text fields (``preset``, ``detector``) are kept. On
any refusal the partial file is deleted.
"""

from __future__ import annotations

from io import BufferedWriter
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from fastapi import Request
from python_multipart import MultipartParser
from python_multipart.exceptions import MultipartParseError
from python_multipart.multipart import parse_options_header

from hydrofdi.api.errors import UploadRefused, UploadTooLarge, mib

if TYPE_CHECKING:
    from python_multipart.multipart import MultipartCallbacks

MCAP_MAGIC = b"\x89MCAP0\r\n"
FIELD_LIMIT = 1024  # bytes of one text field
FORM_SLACK = 64 * 1024  # bytes of the body beyond the file: headers and text fields


class _Form:
    """Callbacks of the push parser: one part at a time."""

    def __init__(self, dest: Path, limit: int, charge: Callable[[int], None]) -> None:
        self.dest, self.limit, self.charge = dest, limit, charge
        self.fields: dict[str, str] = {}
        self.filename = ""
        self.file_bytes = 0
        self._file: BufferedWriter | None = None
        self._headers: dict[bytes, bytes] = {}
        self._field = self._value = b""
        self._name: str | None = None
        self._text = bytearray()
        self._head = b""

    def callbacks(self) -> MultipartCallbacks:
        return {"on_part_begin": self._begin, "on_header_field": self._header_field,
                "on_header_value": self._header_value, "on_header_end": self._header_end,
                "on_headers_finished": self._headers_done, "on_part_data": self._data,
                "on_part_end": self._end}

    def _begin(self) -> None:
        self._headers, self._field, self._value, self._name = {}, b"", b"", None

    def _header_field(self, data: bytes, start: int, end: int) -> None:
        self._field += data[start:end]

    def _header_value(self, data: bytes, start: int, end: int) -> None:
        self._value += data[start:end]

    def _header_end(self) -> None:
        self._headers[self._field.lower()] = self._value
        self._field = self._value = b""

    def _headers_done(self) -> None:
        _, options = parse_options_header(self._headers.get(b"content-disposition", b""))
        self._name = options.get(b"name", b"").decode("utf-8", "replace")
        self._text = bytearray()
        if self._name == "file":
            filename = options.get(b"filename", b"").decode("utf-8", "replace")
            self.filename = Path(filename.replace("\\", "/")).name[:200] or "upload.mcap"
            if self._file is not None:
                raise UploadRefused("send one multipart field 'file', not several")
            self._file = open(self.dest, "wb")  # noqa: SIM115 - closed in _end or close

    def _data(self, data: bytes, start: int, end: int) -> None:
        chunk = data[start:end]
        if self._name != "file":
            self._text += chunk
            if len(self._text) > FIELD_LIMIT:
                raise UploadRefused(f"form field {self._name!r} is longer than {FIELD_LIMIT} bytes")
            return
        if len(self._head) < len(MCAP_MAGIC):
            self._head += chunk[:len(MCAP_MAGIC) - len(self._head)]
            if not MCAP_MAGIC.startswith(self._head):
                raise UploadRefused(f"not an MCAP file: it starts with {self._head!r}, an MCAP "
                                    f"recording starts with {MCAP_MAGIC!r}")
        self.file_bytes += len(chunk)
        if self.file_bytes > self.limit:
            raise UploadTooLarge("the file", self.limit)
        self.charge(len(chunk))
        assert self._file is not None, "the headers of the file part opened it"
        self._file.write(chunk)

    def _end(self) -> None:
        if self._name == "file":
            self.close()
            if len(self._head) < len(MCAP_MAGIC):
                raise UploadRefused(f"not an MCAP file: only {self.file_bytes} bytes, fewer than "
                                    "its 8-byte magic")
        elif self._name:
            self.fields[self._name] = self._text.decode("utf-8", "replace").strip()

    def close(self) -> None:
        if self._file is not None and not self._file.closed:
            self._file.close()

    @property
    def has_file(self) -> bool:
        return self._file is not None


def _free(n_bytes: int) -> None:
    """The budget of an upload whose disk is not bounded."""


async def receive_upload(request: Request, dest: Path, limit: int,
                         charge: Callable[[int], None] = _free) -> tuple[str, dict[str, str]]:
    """Write the ``file`` part of a multipart body to ``dest``; returns its file name
    (without folders) and the text fields. ``charge(n)`` is called for every ``n`` bytes
    of the file written; what it raises refuses the upload.

    Raises UploadRefused (not multipart, not MCAP, no ``file``: 400),
    UploadTooLarge (over ``limit`` bytes: 413) or what ``charge`` raises; ``dest``
    is removed then.
    """
    kind, options = parse_options_header(request.headers.get("content-type", ""))
    boundary = options.get(b"boundary")
    if kind != b"multipart/form-data" or not boundary:
        raise UploadRefused("send the recording as multipart/form-data with the field 'file'")
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit + FORM_SLACK:
        raise UploadTooLarge(f"the upload ({mib(int(declared))})", limit)
    form = _Form(dest, limit, charge)
    parser = MultipartParser(boundary, form.callbacks())
    received = 0
    try:
        async for chunk in request.stream():
            received += len(chunk)
            if received > limit + FORM_SLACK:
                raise UploadTooLarge("the upload", limit)
            parser.write(chunk)
        parser.finalize()
        if not form.has_file:
            raise UploadRefused("the multipart field 'file' is missing")
    except MultipartParseError as error:
        form.close()
        dest.unlink(missing_ok=True)
        raise UploadRefused(f"malformed multipart body: {error}") from None
    except BaseException:
        form.close()
        dest.unlink(missing_ok=True)
        raise
    return form.filename, form.fields
