"""The demo on a small bag: the node in a subprocess, outputs recorded and measured."""

from __future__ import annotations

import math

from farm_stereo_depth.bag.accuracy import Accuracy
from farm_stereo_depth.bag.demo import DemoOptions, DemoSummary, _judge, run_demo
from farm_stereo_depth.bag.frames import FrameRecord, read_frames_csv
from farm_stereo_depth.bag.reader import BagReader


def test_demo_replays_records_and_measures(stereo_bag, tmp_path):
    bag = stereo_bag(frames=6, rate_hz=5.0)
    out = tmp_path / 'demo'
    summary = run_demo(DemoOptions(bag=bag, out_dir=out, drain_s=2.0))
    if not summary.ok:  # the whole summary and the node's log, which a failure shows
        print('\n'.join(summary.lines()), (out / 'node.log').read_text(), sep='\n')
    assert summary.ok, summary.failures
    assert summary.pairs_in == 6
    depth_count = summary.recorded['/depth']
    assert 1 <= depth_count <= 6
    assert summary.recorded['/points2'] == depth_count
    with BagReader(out / 'bag') as recorded:
        assert recorded.topics['/depth'].message_count == depth_count
    rows = read_frames_csv(out / 'frames.csv')
    assert len(rows) == depth_count
    for row in rows:
        assert float(row['match_accuracy_percent']) > 95.0
        assert float(row['depth_abs_error_median_percent']) < 1.0
        assert float(row['latency_ms']) > 0
    assert (out / 'report.png').stat().st_size > 10_000
    assert 'ready' in (out / 'node.log').read_text()
    text = '\n'.join(summary.lines())
    assert 'pairs in: 6 published' in text and 'passed' in text
    # A plane facing the camera is no road: the node's road stage finds none, and says so on
    # its road topics (a grid each pair, no pose) and its road diagnostics.
    assert all(row['road_fit'] == '0' for row in rows)
    assert "road (the node's road topics): found in 0 of" in text
    assert summary.recorded['/road/grid'] == depth_count
    assert summary.recorded.get('/road/pose', 0) == 0


def _record(accuracy_percent, error_percent):
    record = FrameRecord(index=0, stamp_ns=0, matches=100)
    record.accuracy = Accuracy(100, accuracy_percent, error_percent, error_percent, 50.0,
                               error_percent)
    return record


def test_demo_fails_without_outputs_or_with_poor_accuracy(tmp_path):
    options = DemoOptions(bag=tmp_path, out_dir=tmp_path)
    empty = DemoSummary(options=options)
    _judge(empty)
    assert not empty.ok and 'no depth' in empty.failures[0]

    poor = DemoSummary(options=options, records=[_record(40.0, 30.0)])
    _judge(poor)
    assert len(poor.failures) == 2

    good = DemoSummary(options=options, records=[_record(97.0, 1.0)])
    _judge(good)
    assert good.ok and math.isnan(good.output_rate_hz)


def test_demo_uses_the_large_images_profile_and_leaves_the_environment_as_it_was(
        tmp_path, monkeypatch):
    import os

    import pytest

    from farm_stereo_depth.bag.errors import BagError
    from farm_stereo_depth.ros.dds_profile import PROFILE_ENV
    seen = {}

    def fake_run(options, *, log):
        seen['profile'] = os.environ.get(PROFILE_ENV)
        seen['text'] = open(seen['profile'], encoding='utf-8').read()
        raise BagError('stop here')

    monkeypatch.delenv(PROFILE_ENV, raising=False)
    monkeypatch.setattr('farm_stereo_depth.bag.demo._run_demo', fake_run)
    with pytest.raises(BagError):
        run_demo(DemoOptions(bag=tmp_path, out_dir=tmp_path / 'demo'))
    assert 'shm_large_images' in seen['text']
    assert PROFILE_ENV not in os.environ
    assert not os.path.exists(seen['profile'])
    # A profile the user chose is kept.
    chosen = tmp_path / 'mine.xml'
    chosen.write_text('<profiles/>', encoding='utf-8')
    monkeypatch.setenv(PROFILE_ENV, str(chosen))
    with pytest.raises(BagError):
        run_demo(DemoOptions(bag=tmp_path, out_dir=tmp_path / 'demo'))
    assert seen['profile'] == str(chosen)
    assert os.environ[PROFILE_ENV] == str(chosen)


def test_demo_fails_when_the_node_processed_too_few_pairs(tmp_path):
    options = DemoOptions(bag=tmp_path, out_dir=tmp_path)
    few = DemoSummary(options=options, pairs_in=101, records=[_record(97.0, 1.0)],
                      node_counts={'Pairs processed': '2'})
    _judge(few)
    assert not few.ok and 'processed 2 of 101 pairs' in few.failures[0]
    enough = DemoSummary(options=options, pairs_in=101, records=[_record(97.0, 1.0)],
                         node_counts={'Pairs processed': '96'})
    _judge(enough)
    assert enough.ok, enough.failures


def test_demo_summary_claims_only_the_files_it_wrote(tmp_path):
    out = tmp_path / 'demo'
    out.mkdir()
    (out / 'node.log').write_text('ready\n', encoding='utf-8')
    summary = DemoSummary(options=DemoOptions(bag=tmp_path, out_dir=out))
    _judge(summary)
    text = '\n'.join(summary.lines())
    assert f'wrote {out / "node.log"}\n' in text + '\n'
    assert 'report.png' not in text and 'frames.csv' not in text
    assert 'nan Hz' not in text and 'output rate none' in text


def test_demo_refuses_an_output_that_is_a_file(tmp_path):
    import pytest

    from farm_stereo_depth.bag.demo import _prepare
    from farm_stereo_depth.bag.errors import BagError

    target = tmp_path / 'README.md'
    target.write_text('x', encoding='utf-8')
    with pytest.raises(BagError, match='exists and is not a folder'):
        _prepare(target)
    assert target.read_text(encoding='utf-8') == 'x'


class _Diagnostics:
    """Stands in for the demo's events: the node's 'processing' values, one per call."""

    def __init__(self, kernels):
        self.kernels = list(kernels)

    def node_values(self, task, after_s=-math.inf):
        assert task == 'processing'
        value = self.kernels.pop(0) if len(self.kernels) > 1 else self.kernels[0]
        return None if value is None else {'Kernels': value}


class _Running:
    returncode = None

    def poll(self):
        return None


def test_the_replay_waits_while_the_node_loads_its_kernels(tmp_path):
    from farm_stereo_depth.bag.demo import _wait_for_kernels
    from farm_stereo_depth.pipeline.warmup import LOADING

    options = DemoOptions(out_dir=tmp_path, kernel_wait_s=30.0)
    loading = f'{LOADING} (1 s so far)'
    ready = 'numba 0.68.1 (loaded from the cache in 1.0 s)'
    events = _Diagnostics([None, loading, loading, ready])
    said = _wait_for_kernels(events, _Running(), options, tmp_path)
    assert said.startswith(', kernels ready after ')
    # Ready from the first look: nothing to say; still loading past the wait: go on, and say so.
    assert _wait_for_kernels(_Diagnostics(['numpy (FARM_STEREO_DEPTH_JIT=0)']), _Running(),
                             options, tmp_path) == ''
    late = _wait_for_kernels(_Diagnostics([loading]), _Running(),
                             DemoOptions(out_dir=tmp_path, kernel_wait_s=0.3), tmp_path)
    assert 'still load' in late and 'numpy' in late


def _diagnostics(received, processed, in_progress=0, rejected=0):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.serialization import serialize_message

    def status(task, values):
        return DiagnosticStatus(name=f'stereo_depth_node: {task}', values=[
            KeyValue(key=k, value=str(v)) for k, v in values.items()])

    return serialize_message(DiagnosticArray(status=[
        status('input', {'Pairs received': received, 'Pairs rejected': rejected}),
        status('output', {'Pairs processed': processed, 'Pairs dropped': 0, 'Pairs failed': 0,
                          'Pairs in progress': in_progress})]))


def _feed(events, script):
    """Play ``script`` ((delay_s, topic, data), ...) into ``events`` on a thread."""
    import threading
    import time

    fed = []

    def run():
        for delay_s, topic, data in script:
            time.sleep(delay_s)
            events.on_message(topic, data, 0, time.monotonic())
            fed.append(time.monotonic())

    thread = threading.Thread(target=run)
    thread.start()
    return thread, fed


def test_the_drain_waits_for_a_slow_node_and_ends_when_it_holds_no_pair(tmp_path):
    import time

    from farm_stereo_depth.bag.demo import _drain, _Events

    options = DemoOptions(out_dir=tmp_path, drain_s=0.3)
    # A slow node: for 3 drains no output, but its diagnostics say a pair is in progress.
    events = _Events()
    busy = [(0.2, '/diagnostics', _diagnostics(3, 1, in_progress=1)) for _ in range(5)]
    thread, fed = _feed(events, busy + [(0.2, '/depth', b''),
                                        (0.1, '/diagnostics', _diagnostics(3, 3))])
    _drain(events, options, _Running(), pairs_in=3)
    returned = time.monotonic()
    thread.join()
    assert len(fed) == 7 and returned >= fed[-1]
    # Two pairs never reached the node: it holds none, so the drain ends without them.
    events = _Events()
    thread, fed = _feed(events, [(0.1, '/diagnostics', _diagnostics(1, 1))] * 12)
    _drain(events, options, _Running(), pairs_in=3)
    returned = time.monotonic()
    thread.join()
    assert returned < fed[-1]
    # A node that says nothing at all ends it too.
    _drain(_Events(), options, _Running(), pairs_in=3)
