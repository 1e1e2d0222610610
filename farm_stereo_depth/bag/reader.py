"""Read rosbag2 bags (MCAP or sqlite3) as CDR bytes, with every library error made a BagError.

:class:`BagReader` opens a bag directory (with its ``metadata.yaml``) or a bare ``.mcap`` /
``.db3`` file through the rosbags library. A bag directory without ``metadata.yaml`` but with a
single storage file (a recording that was killed before it could write its metadata) is read
from that file.

An MCAP file whose end is missing (truncated: a recorder that lost power) cannot be opened
through its index. It is then read as a stream of records, up to the last complete one, and
iterating over it raises :class:`BagError` at the fault, after every message before it. A
truncated sqlite3 file is read in the same way, through a repaired copy
(:mod:`.sqlite_salvage`): its messages up to the first missing page. Every other fault
(unreadable file, corrupt record, bad metadata) raises :class:`BagError` naming the file and the
problem, where it is met.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
import sqlite3
import struct
from types import TracebackType
from typing import Any, NamedTuple

from .errors import BagError
from .sqlite_salvage import SqliteSalvage

__all__ = ['BagMessage', 'BagReader', 'TopicInfo']


class TopicInfo(NamedTuple):
    """One topic of a bag.

    Attributes
    ----------
    name : str
        Topic name as recorded (fully qualified, ``/left/image_rect``).
    msgtype : str
        Message type, ``package/msg/Name``.
    message_count : int
        Messages on the topic (in a salvaged bag: messages before the fault).
    offered_qos : tuple of rosbags.interfaces.Qos
        QoS profiles the recorded publishers offered; empty when the bag does not say.

    """

    name: str
    msgtype: str
    message_count: int
    offered_qos: tuple[Any, ...]


class BagMessage(NamedTuple):
    """One message of a bag: topic, type, log time and CDR bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


def _read_errors() -> tuple[type[BaseException], ...]:
    from mcap.exceptions import McapError
    from rosbags.rosbag2 import ReaderError

    errors: list[type[BaseException]] = [
        ReaderError, McapError, OSError, EOFError, ValueError, KeyError, IndexError,
        struct.error, sqlite3.Error, RuntimeError]
    try:
        import apsw
    except ImportError:  # pragma: no cover - rosbags requires apsw for sqlite3 storage.
        pass
    else:
        errors.append(apsw.Error)
    return tuple(errors)


def _describe(exc: BaseException) -> str:
    """One line naming an exception and its message."""
    text = ' '.join(str(exc).split()).rstrip('.')
    if len(text) > 200:
        text = text[:197] + '...'
    return f'{type(exc).__name__}: {text}' if text else type(exc).__name__


@dataclass(frozen=True)
class _Salvage:
    """What a stream scan of a damaged MCAP file found."""

    file: Path
    topics: dict[str, TopicInfo]
    message_count: int
    start_ns: int
    end_ns: int
    problem: str


class BagReader:
    """A rosbag2 bag opened for reading, as a context manager.

    Parameters
    ----------
    path : str or Path
        A bag directory, or an ``.mcap`` or ``.db3`` file.

    Raises
    ------
    BagError
        On :meth:`open` (or entering the context), when the path is not a readable bag.

    Examples
    --------
    >>> with BagReader('bags/farm_drive') as bag:          # doctest: +SKIP
    ...     bag.require_topics(['/left/camera_info'])
    ...     for message in bag.messages(['/left/camera_info']):
    ...         print(message.log_time_ns)

    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._reader: Any = None
        self._salvage: _Salvage | None = None
        self._sqlite: SqliteSalvage | None = None
        self._errors = _read_errors()
        self.storage = ''
        self.topics: dict[str, TopicInfo] = {}
        self.start_ns = 0
        self.end_ns = 0
        self.message_count = 0
        self.files: tuple[Path, ...] = ()
        self.ros_distro: str | None = None

    # -- opening ---------------------------------------------------------------------------

    def open(self) -> None:
        """Open the bag and read its topics and counts.

        Raises
        ------
        BagError
            If the path does not exist, is not a bag, or the bag cannot be read.

        """
        if not self.path.exists():
            msg = f'{self.path}: no such bag (expected a bag directory or an .mcap/.db3 file)'
            raise BagError(msg)
        target = self._storage_target()
        from rosbags.rosbag2 import Reader

        try:
            reader = Reader(target)
            reader.open()
        except self._errors as exc:
            database = self._sqlite_file(target)
            if database is not None:
                self._open_sqlite_salvage(database, exc)
                return
            if not self._is_mcap(target):
                msg = (f'{self.path}: cannot read bag ({_describe(exc)}); expected a rosbag2 bag '
                       f'(metadata.yaml with an .mcap or .db3 file, or such a file)')
                raise BagError(msg) from None
            file = target if target.is_file() else sorted(target.glob('*.mcap'))[0]
            try:
                # The metadata may be what is broken: the MCAP file alone has its own index.
                reader = Reader(file)
                reader.open()
                target = file
            except self._errors:
                self._open_salvage(file, exc)
                return
        self._reader = reader
        try:
            self._load_reader_metadata(reader, target)
        except self._errors as exc:
            self.close()
            msg = f'{self.path}: cannot read bag metadata ({_describe(exc)})'
            raise BagError(msg) from None

    def _storage_target(self) -> Path:
        if not self.path.is_dir():
            if self.path.suffix not in ('.mcap', '.db3'):
                msg = (f'{self.path}: not a bag (expected a bag directory with metadata.yaml, or '
                       f'an .mcap or .db3 file)')
                raise BagError(msg)
            return self.path
        if (self.path / 'metadata.yaml').is_file():
            return self.path
        files = sorted(self.path.glob('*.mcap')) + sorted(self.path.glob('*.db3'))
        if len(files) == 1:
            return files[0]
        msg = (f'{self.path}: not a bag (no metadata.yaml, and {len(files)} storage files where '
               f'one .mcap or .db3 file was expected)')
        raise BagError(msg)

    def _is_mcap(self, target: Path) -> bool:
        if target.is_file():
            return target.suffix == '.mcap'
        files = sorted(target.glob('*.mcap'))
        return len(files) == 1 and not any(target.glob('*.db3'))

    def _load_reader_metadata(self, reader: Any, target: Path) -> None:
        topics: dict[str, TopicInfo] = {}
        for connection in reader.connections:
            qos = tuple(getattr(connection.ext, 'offered_qos_profiles', ()) or ())
            known = topics.get(connection.topic)
            if known is None:
                topics[connection.topic] = TopicInfo(connection.topic, connection.msgtype,
                                                     int(connection.msgcount), qos)
            else:
                topics[connection.topic] = known._replace(
                    message_count=known.message_count + int(connection.msgcount),
                    offered_qos=known.offered_qos + qos)
        self.topics = topics
        self.message_count = int(reader.message_count)
        if self.message_count:
            self.start_ns = int(reader.start_time)
            self.end_ns = int(reader.end_time) - 1
        self.storage = self._storage_name(target)
        self.ros_distro = reader.ros_distro
        if target.is_dir():
            self.files = tuple(sorted(p for p in target.iterdir()
                                      if p.suffix in ('.mcap', '.db3')))
        else:
            self.files = (target,)

    @staticmethod
    def _storage_name(target: Path) -> str:
        if target.is_file():
            return 'mcap' if target.suffix == '.mcap' else 'sqlite3'
        return 'mcap' if any(target.glob('*.mcap')) else 'sqlite3'

    @staticmethod
    def _sqlite_file(target: Path) -> Path | None:
        """Return the one .db3 file of ``target`` if it is an sqlite3 bag, else ``None``."""
        if target.is_file():
            return target if target.suffix == '.db3' else None
        files = sorted(target.glob('*.db3'))
        return files[0] if len(files) == 1 and not any(target.glob('*.mcap')) else None

    def _open_sqlite_salvage(self, file: Path, cause: BaseException) -> None:
        try:
            salvage = SqliteSalvage.open(file)
        except BagError as exc:
            msg = (f'{self.path}: cannot read bag ({_describe(cause)}; {exc}); expected a '
                   f'rosbag2 bag (metadata.yaml with an .mcap or .db3 file, or such a file)')
            raise BagError(msg) from None
        if salvage.message_count == 0:
            salvage.close()
            msg = (f'{self.path}: cannot read bag ({_describe(cause)}; no message of it can be '
                   f'read: {salvage.problem})')
            raise BagError(msg)
        self._sqlite = salvage
        self.topics = {name: TopicInfo(name, t.msgtype, t.message_count,
                                       _parse_qos(t.offered_qos))
                       for name, t in salvage.topics.items()}
        self.message_count = salvage.message_count
        self.start_ns, self.end_ns = salvage.start_ns, salvage.end_ns
        self.storage = 'sqlite3'
        self.files = (file,)

    def _open_salvage(self, file: Path, cause: BaseException) -> None:
        salvage = _scan_mcap_stream(file, self._errors)
        if salvage.message_count == 0:
            msg = (f'{self.path}: cannot read bag ({_describe(cause)}; '
                   f'reading it as a stream found no message: {salvage.problem})')
            raise BagError(msg)
        self._salvage = salvage
        self.topics = salvage.topics
        self.message_count = salvage.message_count
        self.start_ns = salvage.start_ns
        self.end_ns = salvage.end_ns
        self.storage = 'mcap'
        self.files = (file,)

    # -- state -----------------------------------------------------------------------------

    @property
    def duration_ns(self) -> int:
        """Time from the first to the last message, ns (0 for an empty bag)."""
        return max(0, self.end_ns - self.start_ns) if self.message_count else 0

    @property
    def damaged(self) -> str | None:
        """Why the bag is read as a stream up to a fault, or None for a sound bag."""
        if self._sqlite is not None:
            return self._sqlite.problem
        return self._salvage.problem if self._salvage is not None else None

    def require_topics(self, names: Iterable[str]) -> None:
        """Raise :class:`BagError` naming every topic of ``names`` the bag does not have."""
        missing = [name for name in names if name not in self.topics]
        if missing:
            have = ', '.join(sorted(self.topics)) or 'none'
            msg = (f'{self.path}: topic(s) missing from the bag: {", ".join(missing)} '
                   f'(the bag has: {have})')
            raise BagError(msg)

    def messages(self, topics: Collection[str] | None = None, *,
                 start_ns: int | None = None) -> Iterator[BagMessage]:
        """Yield messages in log-time order (a salvaged bag: in file order).

        Parameters
        ----------
        topics : collection of str, optional
            Topics to read; all when None. Topics must exist (see :meth:`require_topics`).
        start_ns : int, optional
            Skip messages logged before this time.

        Raises
        ------
        BagError
            At a record that cannot be read, after every message before it was yielded.

        """
        if self._reader is None and self._salvage is None and self._sqlite is None:
            msg = f'{self.path}: bag is not open'
            raise BagError(msg)
        if topics is not None:
            self.require_topics(topics)
        wanted = set(self.topics) if topics is None else set(topics)
        if self._salvage is not None:
            yield from self._salvage_messages(wanted, start_ns)
            return
        if self._sqlite is not None:
            try:
                for topic, msgtype, log_time_ns, data in self._sqlite.messages():
                    if topic in wanted and (start_ns is None or log_time_ns >= start_ns):
                        yield BagMessage(topic, msgtype, log_time_ns, data)
            except BagError as exc:
                msg = f'{self.path}: {exc}'
                raise BagError(msg) from None
            return
        connections = [c for c in self._reader.connections if c.topic in wanted]
        if not connections:
            return
        count = 0
        try:
            for connection, log_time_ns, data in self._reader.messages(connections,
                                                                      start=start_ns):
                count += 1
                yield BagMessage(connection.topic, connection.msgtype, int(log_time_ns),
                                 bytes(data))
        except self._errors as exc:
            msg = (f'{self.path}: bag is corrupt after {count} message(s) read '
                   f'({_describe(exc)})')
            raise BagError(msg) from None

    def _salvage_messages(self, wanted: set[str], start_ns: int | None) -> Iterator[BagMessage]:
        assert self._salvage is not None
        salvage = self._salvage
        from mcap.records import Channel, Message, Schema
        from mcap.stream_reader import StreamReader

        channels: dict[int, tuple[str, str]] = {}
        schemas: dict[int, str] = {}
        seen = 0
        with salvage.file.open('rb') as stream:
            try:
                for record in StreamReader(stream).records:
                    if isinstance(record, Message):
                        seen += 1
                        topic, msgtype = channels.get(record.channel_id, ('', ''))
                        if topic in wanted and (start_ns is None or record.log_time >= start_ns):
                            yield BagMessage(topic, msgtype, int(record.log_time),
                                             bytes(record.data))
                        if seen >= salvage.message_count:
                            break
                    elif isinstance(record, Channel):
                        channels[record.id] = (record.topic, schemas.get(record.schema_id, ''))
                    elif isinstance(record, Schema):
                        schemas[record.id] = record.name
            except self._errors as exc:
                msg = (f'{self.path}: bag is corrupt after {seen} message(s) read '
                       f'({_describe(exc)})')
                raise BagError(msg) from None
        msg = (f'{self.path}: bag is truncated or corrupt after {seen} message(s) '
               f'({salvage.problem})')
        raise BagError(msg)

    # -- closing ---------------------------------------------------------------------------

    def close(self) -> None:
        """Close the bag; safe to call twice."""
        reader, self._reader = self._reader, None
        self._salvage = None
        sqlite, self._sqlite = self._sqlite, None
        if sqlite is not None:
            sqlite.close()
        if reader is not None:
            try:
                reader.close()
            except self._errors:
                pass

    def __enter__(self) -> BagReader:
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def _parse_qos(text: str) -> tuple[Any, ...]:
    """QoS profiles of a topic as rosbag2 stores them (YAML text); () if unreadable."""
    if not text:
        return ()
    from rosbags.rosbag2.metadata import parse_qos

    try:
        return tuple(parse_qos(text))
    except Exception:  # noqa: BLE001 - QoS text of a damaged file: informative only
        return ()


def _scan_mcap_stream(file: Path, errors: tuple[type[BaseException], ...]) -> _Salvage:
    """Read an MCAP file record by record up to its first fault; count what is there."""
    from mcap.records import Channel, Footer, Message, Schema
    from mcap.stream_reader import StreamReader
    from rosbags.rosbag2.metadata import parse_qos

    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str, tuple[Any, ...]]] = {}
    counts: dict[int, int] = {}
    total = 0
    start_ns, end_ns = 2**63 - 1, 0
    problem = 'the file ends without its summary and footer'
    with file.open('rb') as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Message):
                    if record.channel_id not in channels:
                        problem = f'message on unknown channel {record.channel_id}'
                        break
                    total += 1
                    counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
                    start_ns = min(start_ns, int(record.log_time))
                    end_ns = max(end_ns, int(record.log_time))
                elif isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    qos: tuple[Any, ...] = ()
                    if 'offered_qos_profiles' in record.metadata:
                        try:
                            qos = tuple(parse_qos(record.metadata['offered_qos_profiles']))
                        except errors:
                            qos = ()
                    channels[record.id] = (record.topic, schemas.get(record.schema_id, ''), qos)
                elif isinstance(record, Footer):
                    problem = 'the file has a footer but its index cannot be read'
        except errors as exc:
            size = file.stat().st_size
            problem = (f'{file.name} is cut short or corrupt near byte {stream.tell()} of {size}: '
                       f'{_describe(exc)}')
    topics: dict[str, TopicInfo] = {}
    for channel_id, (topic, msgtype, qos) in channels.items():
        count = counts.get(channel_id, 0)
        known = topics.get(topic)
        if known is None:
            topics[topic] = TopicInfo(topic, msgtype, count, qos)
        else:
            topics[topic] = known._replace(message_count=known.message_count + count)
    if not total:
        start_ns = 0
    return _Salvage(file, topics, total, start_ns, end_ns, problem)
