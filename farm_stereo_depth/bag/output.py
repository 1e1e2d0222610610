"""What offline processing writes for a bag: the output bag, ``frames.csv`` and ``report.png``.

:class:`BagOutput` takes the :class:`~.pair_worker.PairDone` of every pair, in pair order, and
writes its messages into an MCAP bag at the input's log times, keeps its row for ``frames.csv``
and its pictures for the report; :meth:`BagOutput.close` finishes the bag (kept readable on any
exit, see :class:`~.writer.BagWriter`), then writes ``frames.csv`` and, if asked, the report.
``bag process`` writes through it in its own process; ``fleet process`` in a worker of the
cluster, so that the output data never passes through the driver.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
import dataclasses
from pathlib import Path
import shutil
from typing import Any

from .errors import BagError
from .frames import FrameRecord, write_frames_csv
from .inputs import InputTopics
from .msgtypes import CAMERA_INFO, DIAGNOSTIC_ARRAY, DISPARITY_IMAGE, IMAGE, POINT_CLOUD2
from .pair_worker import PairDone
from .report import Snapshot, write_report
from .road import ROAD_TOPICS, RoadRun
from .writer import BagWriter

__all__ = ['OUTPUT_FILES', 'OUTPUT_TOPICS', 'BagOutput', 'OutputPaths', 'prepare_out_dir']

#: Output topic (relative to the input namespace, or absolute) and its message type.
OUTPUT_TOPICS = (('depth', IMAGE), ('depth/camera_info', CAMERA_INFO),
                 ('points2', POINT_CLOUD2), ('disparity', DISPARITY_IMAGE),
                 ('/diagnostics', DIAGNOSTIC_ARRAY))

#: What an output folder holds.
OUTPUT_FILES = ('bag', 'frames.csv', 'report.png')


def prepare_out_dir(out_dir: Path, overwrite: bool) -> None:
    """Make ``out_dir`` ready for a new result; an earlier one is replaced only with overwrite.

    Raises
    ------
    BagError
        When it holds an earlier result and ``overwrite`` is False, or is not a folder.

    """
    targets = [out_dir / name for name in OUTPUT_FILES]
    present = [p for p in targets if p.exists()]
    if present and not overwrite:
        msg = (f'{out_dir}: holds an earlier result ({", ".join(p.name for p in present)}); '
               f'choose another --out or pass --overwrite')
        raise BagError(msg)
    if out_dir.exists() and not out_dir.is_dir():
        msg = f'{out_dir}: exists and is not a folder'
        raise BagError(msg)
    for path in present:
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
    out_dir.mkdir(parents=True, exist_ok=True)


class OutputPaths:
    """The files of an output folder ``out_dir`` (see :data:`OUTPUT_FILES`)."""

    out_dir: Path

    @property
    def bag(self) -> Path:
        """The output bag."""
        return self.out_dir / 'bag'

    @property
    def frames_csv(self) -> Path:
        """The per-pair table."""
        return self.out_dir / 'frames.csv'

    @property
    def report(self) -> Path:
        """The report picture."""
        return self.out_dir / 'report.png'


class BagOutput(OutputPaths):
    """The outputs of one bag, written pair by pair.

    Parameters
    ----------
    out_dir : Path
        The folder (it exists; see :func:`prepare_out_dir`).
    topics : InputTopics
        The input topics, whose namespace the output topics take.
    compression : {'zstd', 'none'}
        Chunk compression of the output MCAP (:class:`.writer.BagWriter`): with zstd the
        sample drive's output is 151 MB instead of 257 MB (float depth and disparity images
        compress little); compressing took 6 ms per depth or disparity image on the 2-core
        AMD EPYC VM, under load.
    road : RoadRun, optional
        The road stage, run here on each pair's depth in pair order (its smoothing needs
        them so, whatever the number of pipeline workers); its topics are written beside.

    Raises
    ------
    BagError
        From :meth:`open`, when the output bag cannot be created.

    """

    def __init__(self, out_dir: str | Path, topics: InputTopics, *,
                 compression: str = 'zstd', road: RoadRun | None = None) -> None:
        self.out_dir = Path(out_dir)
        self.road = road
        self.topics = topics
        self.writer = BagWriter(self.bag, compression=compression)
        self.records: list[FrameRecord] = []
        self.rejected: Counter[str] = Counter()
        self.snapshots: list[Snapshot] = []
        self.written: dict[str, int] = {}
        self._topic_of = {name: topics.output(name) if not name.startswith('/') else name
                          for name, _ in self._topic_types}
        self._topic_of['road_diagnostics'] = '/diagnostics'

    @property
    def _topic_types(self) -> tuple[tuple[str, str], ...]:
        return OUTPUT_TOPICS + (ROAD_TOPICS if self.road is not None else ())

    def open(self) -> None:
        """Create the output bag with its topics."""
        self.writer.open()
        self.open_topics()

    def open_topics(self) -> None:
        """Add the output topics to the open bag."""
        for name, msgtype in self._topic_types:
            self.writer.add_topic(self._topic_of[name], msgtype)

    def write(self, done: PairDone) -> None:
        """Write one pair's messages and keep its row and pictures (pairs come in order)."""
        record = done.record
        self.records.append(record)
        if not record.ok:
            self.rejected[record.status.removeprefix('rejected: ')] += 1
        outputs = dict(done.outputs)
        snapshot = done.snapshot
        if self.road is not None and record.ok and done.depth_m is not None:
            road = self.road.run(done.depth_m, done.calibration, stamp_ns=done.stamp_ns,
                                 images=done.grey, matches=done.matches,
                                 header=_header(done.header))
            outputs.update(road.outputs)
            record.road = road.record
            record.timings_ms['road'] = road.time_ms
            if snapshot is not None:
                snapshot = dataclasses.replace(snapshot, grid=road.grid)
        for name, data in outputs.items():
            topic = self._topic_of['/diagnostics' if name == 'diagnostics' else name]
            self.writer.write(topic, data, done.log_time_ns)
        if snapshot is not None:
            self.snapshots.append(snapshot)

    def close_bag(self) -> None:
        """Finish the output bag (index, ``metadata.yaml``); safe to call twice."""
        try:
            self.writer.close()
        finally:
            self.written = dict(self.writer.counts)

    def write_tables(self, *, report: bool, title: str, lines: Sequence[str] = ()) -> None:
        """Write ``frames.csv`` and, if ``report`` and there are pairs, ``report.png``."""
        write_frames_csv(self.frames_csv, self.records)
        if report and self.records:
            write_report(self.report, self.records,
                         sorted(self.snapshots, key=lambda s: s.index), title=title,
                         lines=lines)


def _header(parts: tuple[int, int, str] | None) -> Any:
    """Make the std_msgs/Header of a pair's (sec, nanosec, frame_id)."""
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header

    sec, nanosec, frame_id = parts if parts is not None else (0, 0, '')
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id)
