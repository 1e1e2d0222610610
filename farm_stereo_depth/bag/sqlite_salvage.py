"""Reading what is left of a truncated rosbag2 sqlite3 file (a recorder killed mid-write).

SQLite refuses a file shorter than its header says ("database disk image is malformed"), even
when most of its pages are there. :class:`SqliteSalvage` copies the file to a temporary one cut
to whole pages, with the header's page count set to the pages present, and reads it through
Python's ``sqlite3``: the schema and the ``topics`` table (at the start of the file) and then
the ``messages`` rows in insertion order, up to the first page that is missing. The input file
is never changed; the copy is removed by :meth:`SqliteSalvage.close`.
"""

from __future__ import annotations

from collections.abc import Iterator
import os
from pathlib import Path
import shutil
import sqlite3
import struct
import tempfile
from typing import Any, NamedTuple

from .errors import BagError

__all__ = ['SqliteSalvage', 'SqliteTopic']

_MAGIC = b'SQLite format 3\x00'
_HEADER_BYTES = 100


class SqliteTopic(NamedTuple):
    """A topic of the salvaged file: its name, type, QoS text, and messages readable."""

    name: str
    msgtype: str
    offered_qos: str
    message_count: int


def _page_size(header: bytes) -> int:
    size = int(struct.unpack('>H', header[16:18])[0])
    return 65536 if size == 1 else size


class SqliteSalvage:
    """The readable part of a damaged rosbag2 ``.db3`` file.

    Use :meth:`open`; iterate :meth:`messages`; :meth:`close` when done.

    Attributes
    ----------
    file : Path
        The damaged file.
    topics : dict of str to SqliteTopic
        Topics with the number of their messages that can be read.
    message_count, start_ns, end_ns : int
        Readable messages, and the first and last log time among them (ns).
    problem : str
        Why the file was salvaged and where it ends.

    """

    def __init__(self, file: Path, copy: Path) -> None:
        self.file = file
        self._copy = copy
        self._connection: sqlite3.Connection | None = None
        self.topics: dict[str, SqliteTopic] = {}
        self._topic_ids: dict[int, tuple[str, str]] = {}
        self.message_count = 0
        self.start_ns = 0
        self.end_ns = 0
        self.problem = ''

    @classmethod
    def open(cls, file: str | Path) -> SqliteSalvage:
        """Copy ``file`` into a readable form and count what can be read from it.

        Raises
        ------
        BagError
            If it is not an SQLite file, or not even its schema and topics can be read.

        """
        path = Path(file)
        try:
            with path.open('rb') as stream:
                header = stream.read(_HEADER_BYTES)
            size = path.stat().st_size
        except OSError as exc:
            msg = f'{path}: cannot read ({exc.strerror})'
            raise BagError(msg) from None
        if len(header) < _HEADER_BYTES or not header.startswith(_MAGIC):
            msg = f'{path.name} is not an SQLite file (no SQLite header)'
            raise BagError(msg)
        page = _page_size(header)
        pages = size // page
        declared = int(struct.unpack('>I', header[28:32])[0])
        handle, name = tempfile.mkstemp(prefix='salvage_', suffix='.db3')
        os.close(handle)
        copy = Path(name)
        salvage = cls(path, copy)
        try:
            with path.open('rb') as source, copy.open('wb') as target:
                shutil.copyfileobj(source, target)
                target.truncate(pages * page)
            with copy.open('r+b') as target:
                target.seek(28)
                target.write(struct.pack('>I', pages))
            salvage._scan(declared, pages)
        except BaseException:
            salvage.close()
            raise
        return salvage

    def _connect(self) -> sqlite3.Connection:
        if self._connection is None:
            self._connection = sqlite3.connect(f'file:{self._copy}?mode=ro', uri=True)
        return self._connection

    def _scan(self, declared_pages: int, pages: int) -> None:
        connection = self._connect()
        try:
            columns = {row[1] for row in connection.execute('PRAGMA table_info(topics)')}
            qos_column = 'offered_qos_profiles' if 'offered_qos_profiles' in columns else "''"
            rows = connection.execute(
                f'SELECT id, name, type, {qos_column} FROM topics').fetchall()  # noqa: S608
        except sqlite3.DatabaseError as exc:
            msg = (f'{self.file.name} is cut short or corrupt: not even its topics can be read '
                   f'({exc})')
            raise BagError(msg) from None
        if not rows:
            msg = f'{self.file.name} is cut short or corrupt: it has no topics'
            raise BagError(msg)
        self._topic_ids = {int(r[0]): (str(r[1]), str(r[2])) for r in rows}
        qos = {int(r[0]): str(r[3] or '') for r in rows}
        counts: dict[int, int] = dict.fromkeys(self._topic_ids, 0)
        start, end = 2**63 - 1, 0
        fault = ''
        try:
            # The data too: a message whose overflow pages are missing is not readable.
            for topic_id, stamp, _data in connection.execute(
                    'SELECT topic_id, timestamp, data FROM messages ORDER BY id'):
                if topic_id in counts:
                    counts[topic_id] += 1
                    start, end = min(start, int(stamp)), max(end, int(stamp))
        except sqlite3.DatabaseError as exc:
            fault = str(exc)
        self.message_count = sum(counts.values())
        self.start_ns, self.end_ns = (start, end) if self.message_count else (0, 0)
        self.topics = {name: SqliteTopic(name, msgtype, qos[i], counts[i])
                       for i, (name, msgtype) in self._topic_ids.items()}
        where = f'{pages} of its {declared_pages} pages are there' if declared_pages > pages \
            else 'a page cannot be read'
        self.problem = (f'{self.file.name} is cut short or corrupt ({where}'
                        + (f': {fault}' if fault else '') + ')')

    def messages(self) -> Iterator[tuple[str, str, int, bytes]]:
        """Yield (topic, type, log time ns, CDR bytes) in insertion order, up to the fault.

        Raises
        ------
        BagError
            At the fault, after every message before it.

        """
        connection = self._connect()
        seen = 0
        try:
            for topic_id, stamp, data in connection.execute(
                    'SELECT topic_id, timestamp, data FROM messages ORDER BY id'):
                if topic_id not in self._topic_ids:
                    continue
                seen += 1
                topic, msgtype = self._topic_ids[topic_id]
                yield topic, msgtype, int(stamp), bytes(data)
                if seen >= self.message_count:
                    break
        except sqlite3.DatabaseError:
            pass
        msg = f'bag is truncated or corrupt after {seen} message(s) ({self.problem})'
        raise BagError(msg)

    def close(self) -> None:
        """Close the copy and remove it; safe to call twice."""
        connection, self._connection = self._connection, None
        if connection is not None:
            connection.close()
        try:
            self._copy.unlink()
        except FileNotFoundError:
            pass

    def __enter__(self) -> SqliteSalvage:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
