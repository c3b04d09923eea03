"""Recover a recording whose writer never finished (kill -9, power loss, full disk).

Such a file has no summary and no footer, and usually ends inside a chunk:
hydrofdi reads it (``reader.py``), but the ``mcap`` package's ``make_reader``
does not. :func:`recover` copies the intact part of its data section, in file
order, into a new file and then writes what the writer would have written
when closing: DataEnd, a summary (Schema, Channel, Statistics, Chunk Index,
Attachment Index, Metadata Index records) and the footer.

- Complete chunks are copied byte for byte, each followed by a fresh Message
  Index. A chunk that also holds messages of a channel no Channel record
  declares, or records that do not belong in a chunk, is rebuilt without them
  (the ``mcap`` reader fails on an undeclared channel); they are counted.
- Copying stops at the first record that is cut short or damaged (a chunk that
  does not decompress or fails its CRC), as the reader does: what follows it
  cannot be placed in time. Those bytes are lost, and counted.
- Old Message Index, Chunk Index, Statistics and summary records are dropped
  and rebuilt from what was kept; no Chunk Index when messages were kept
  outside chunks (a reader that finds Chunk Indexes reads only the chunks).
- Chunk contents are checked from their Message Index when it accounts for
  every record (hydrofdi's own chunks), else read record by record through
  the ``mcap`` library (``unindexed.py``).

:func:`recover_folder` does this in place for every ``*.mcap`` file of a folder
that has no footer (the live recorder's files left by a crash). The recovered
file takes the original name; the original is kept beside it as
``NAME.mcap.broken``, a name that ``*.mcap`` does not match, so it is never
recovered twice nor listed as a recording. Call it before recorders start.

Example::

    report = recover("live/rig-20240101T120000.mcap", "rig-recovered.mcap")
    print(report.text())
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import BinaryIO

from hydrofdi.errors import HydroFDIError, ParameterError, RecordingError
from hydrofdi.io import records as rec
from hydrofdi.io.salvage import Salvage
from hydrofdi.io.scan import NotRegularFile, open_regular

BROKEN_SUFFIX = ".broken"
@dataclass(frozen=True)
class RecoveryReport:
    """What :func:`recover` kept and lost.

    ``chunks`` and ``messages`` kept (``topics``: messages kept per topic);
    ``bytes_in`` the input's size and ``bytes_lost`` the bytes of its data
    section not kept (from the first unreadable record to the end of the
    file), in bytes; ``dropped_records`` left out of kept chunks; ``problem``
    why copying stopped early (``""`` if the data section was whole);
    ``had_footer`` whether the input was finished. :func:`recover_folder` sets
    ``original`` (where the input was kept) or ``error`` (nothing was changed).
    """

    in_path: str
    out_path: str
    chunks: int = 0
    messages: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    bytes_in: int = 0
    bytes_lost: int = 0
    dropped_records: int = 0
    problem: str = ""
    had_footer: bool = False
    original: str = ""
    error: str = ""

    def text(self) -> str:
        """A few lines for people: what was kept, what was lost and why."""
        if self.error:
            return f"{self.in_path}: not recovered, left as it was: {self.error}"
        count = _count_text
        per_topic = ", ".join(f"{t} {count(n)}" for t, n in self.topics.items())
        lines = [f"{self.in_path} -> {self.out_path}",
                 f"kept: {count(self.chunks)} chunk(s), {count(self.messages)} message(s)"
                 + (f" ({per_topic})" if per_topic else "")]
        if self.bytes_lost:
            share = 100 * self.bytes_lost / self.bytes_in if self.bytes_in else 0.0
            lines.append(f"lost: the last {count(self.bytes_lost)} bytes ({share:.1f} % of the "
                         f"file): {self.problem}")
        else:
            lines.append("lost: nothing" + ("" if self.had_footer else
                                            " (the input had no summary or footer: its writer "
                                            "never finished)"))
        if self.dropped_records:
            lines.append(f"left out: {count(self.dropped_records)} record(s) inside chunks "
                         "(messages of an undeclared channel, or records that are no Schema, "
                         "Channel or Message)")
        if self.original:
            lines.append(f"the original is kept as {self.original}")
        return "\n".join(lines)


def recover(in_path: str | os.PathLike[str], out_path: str | os.PathLike[str]) -> RecoveryReport:
    """Write the intact part of ``in_path`` to ``out_path`` as a finished MCAP file.

    See the module docstring for what is kept. ``out_path`` is written under a
    temporary name and renamed when complete, so it is never half written.
    Raises ``RecordingError`` if ``in_path`` is not an MCAP file or cannot be
    read, ``ParameterError`` if both paths name one file.
    """
    src_path, dst_path = os.fspath(in_path), os.fspath(out_path)
    if os.path.abspath(src_path) == os.path.abspath(dst_path) or (
            os.path.exists(dst_path) and os.path.exists(src_path)
            and os.path.samefile(src_path, dst_path)):
        raise ParameterError("out_path", dst_path, "a file other than the input (the input is "
                             "kept as it is; recover_folder recovers files in place)")
    try:
        src = open_regular(src_path)
    except FileNotFoundError:
        raise RecordingError(src_path, "no such file; check the path") from None
    except NotRegularFile as error:
        raise RecordingError(src_path, error.args[0]) from None
    except OSError as error:
        raise RecordingError(src_path, f"cannot be read ({_reason(error)})") from None
    part = f"{dst_path}.part"
    try:
        with src, _open_out(part) as dst:
            salvage = Salvage(src, dst, src_path)
            salvage.run()
        os.replace(part, dst_path)
    except OSError as error:
        _remove(part)
        raise RecordingError(dst_path, f"cannot be written ({_reason(error)})") from None
    except BaseException:
        _remove(part)
        raise
    return _report(salvage, src_path, dst_path)


def _report(salvage: Salvage, in_path: str, out_path: str) -> RecoveryReport:
    topics: dict[str, int] = {}
    of = salvage.topics  # made once: a file may declare 65 535 channels
    for cid, n in salvage.counts.items():
        topics[of[cid]] = topics.get(of[cid], 0) + n
    lost = salvage.size - salvage.stop if salvage.problem else 0
    return RecoveryReport(in_path, out_path, salvage.chunks, sum(salvage.counts.values()),
                          {t: n for t, n in topics.items() if n}, salvage.size, lost,
                          salvage.dropped, salvage.problem,
                          salvage.finished and has_footer(in_path))


def recover_folder(folder: str | os.PathLike[str], suffix: str = BROKEN_SUFFIX) -> list[RecoveryReport]:
    """Recover in place every ``*.mcap`` file of ``folder`` that has no footer.

    The original is kept as ``NAME.mcap`` + ``suffix``. A file that cannot be
    recovered is left untouched and reported with ``error`` set; this never
    raises for one file's problem. A missing folder gives ``[]``. Symbolic
    links are not followed.
    """
    root = Path(folder)
    if not root.is_dir():
        return []
    reports = []
    for path in sorted(root.glob("*.mcap")):
        if path.is_symlink() or not path.is_file() or has_footer(path):
            continue
        reports.append(_recover_in_place(path, suffix))
    return reports


def has_footer(path: str | os.PathLike[str]) -> bool:
    """Whether the file ends with an MCAP footer record and magic (its writer finished)."""
    tail_size = rec.FOOTER_SIZE + len(rec.MAGIC)
    try:
        with open_regular(os.fspath(path)) as f:
            size = os.fstat(f.fileno()).st_size
            if size < len(rec.MAGIC) + tail_size:
                return False
            f.seek(size - tail_size)
            tail = f.read(tail_size)
    except (OSError, NotRegularFile):
        return False
    return tail.endswith(rec.MAGIC) and rec.RECORD_HEAD.unpack_from(tail) == (rec.FOOTER, 20)


def _recover_in_place(path: Path, suffix: str) -> RecoveryReport:
    kept, fresh = _free_name(path, suffix), path.with_name(path.name + ".recovered")
    try:
        report = recover(path, fresh)
        if not (kept.exists() and os.path.samefile(kept, path)):  # not kept by an earlier try
            _keep(path, kept)
        os.replace(fresh, path)
    except (HydroFDIError, OSError) as error:
        _remove(str(fresh))
        return RecoveryReport(str(path), str(path), error=str(error))
    return replace(report, out_path=str(path), original=str(kept))


def _free_name(path: Path, suffix: str) -> Path:
    """``NAME.mcap.broken``, or the same file if an interrupted recovery kept it there,
    else ``NAME.mcap.broken.2``, ``.3``, ..."""
    candidate, n = path.with_name(path.name + suffix), 1
    while candidate.exists() and not os.path.samefile(candidate, path):
        n += 1
        candidate = path.with_name(f"{path.name}{suffix}.{n}")
    return candidate


def _keep(path: Path, kept: Path) -> None:
    """A second name for the original (a hard link: the original name never disappears)."""
    try:
        os.link(path, kept)
    except OSError:  # no hard links on this file system
        shutil.copy2(path, kept)


def _open_out(path: str) -> BinaryIO:
    return open(path, "wb")  # noqa: SIM115 - closed by the caller's with


def _remove(path: str) -> None:
    try:
        os.remove(path)
    except OSError:
        pass


def _reason(error: Exception) -> str:
    return (error.strerror if isinstance(error, OSError) else None) or str(error)


def _count_text(n: int) -> str:
    return f"{n:,}".replace(",", " ")
