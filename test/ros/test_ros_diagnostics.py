"""Rates, percentiles, levels and the diagnostic_updater shape, on a fake steady clock."""

import math

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest

from farm_stereo_depth.ros.diagnostics import (
    ERROR,
    OK,
    WARN,
    FrequencyMonitor,
    RollingStats,
    TaskReport,
    to_diagnostic_array,
)
from farm_stereo_depth.ros.handover import HandoverCounters
from farm_stereo_depth.ros.health import HealthLimits, NodeStats, ResultSummary, assess
from farm_stereo_depth.ros.sync import SyncCounters

S = 1_000_000_000


class FakeClock:
    def __init__(self):
        self.now = 1000 * S

    def __call__(self):
        return self.now


def test_frequency_of_a_steady_stream_and_of_a_stopped_one():
    clock = FakeClock()
    monitor = FrequencyMonitor(window_s=2.0, clock=clock)
    for _ in range(100):  # 25 Hz for 4 s
        clock.now += S // 25
        monitor.tick()
    assert monitor.rate_hz() == pytest.approx(25.0, rel=0.03)
    assert monitor.total == 100
    clock.now += 3 * S
    assert monitor.rate_hz() == 0.0
    assert monitor.seconds_since_last() == pytest.approx(3.0)


def test_frequency_during_the_first_window():
    clock = FakeClock()
    monitor = FrequencyMonitor(window_s=5.0, clock=clock)
    for _ in range(10):
        clock.now += S // 10
        monitor.tick()
    assert monitor.rate_hz() == pytest.approx(10.0)


def test_rolling_stats_percentiles_of_known_samples():
    stats = RollingStats(size=100)
    assert math.isnan(stats.summary().mean)
    for value in range(1, 201):  # only the last 100 (101..200) stay
        stats.add(float(value))
    stats.add(float('nan'))
    summary = stats.summary()
    assert summary.count == 100
    assert summary.mean == pytest.approx(150.5)
    assert summary.p50 == pytest.approx(np.percentile(np.arange(101, 201), 50))
    assert summary.p95 == pytest.approx(np.percentile(np.arange(101, 201), 95))
    assert summary.max == 200.0


def test_merge_summary_keeps_the_worst_level():
    report = TaskReport('x')
    report.merge_summary(OK, 'fine')
    report.merge_summary(WARN, 'slow')
    report.merge_summary(OK, 'ignored')
    report.merge_summary(WARN, 'few')
    assert (report.level, report.message) == (WARN, 'slow; few')
    # As DiagnosticStatusWrapper.mergeSummary: problems accumulate, the worst level wins.
    report.merge_summary(ERROR, 'gone')
    assert (report.level, report.message) == (ERROR, 'slow; few; gone')


def test_diagnostic_array_shape():
    report = TaskReport('input')
    report.merge_summary(WARN, 'pair rate too low')
    report.add('Pair rate (Hz)', 12.3456)
    report.add('Pairs received', 7)
    array = to_diagnostic_array([report], node_name='stereo_depth_node', hardware_id='rig7')
    (status,) = array.status
    assert status.name == 'stereo_depth_node: input'
    assert status.hardware_id == 'rig7'
    assert status.level == DiagnosticStatus.WARN
    assert status.message == 'pair rate too low'
    assert [(kv.key, kv.value) for kv in status.values] == [('Pair rate (Hz)', '12.35'),
                                                           ('Pairs received', '7')]


def _result(matches=500, uniformity=60.0):
    return ResultSummary(method='improved', left_points=4000, right_points=4100,
                         initial_matches=900, matches=matches, energy_kept_ratio=0.8,
                         uniformity_percent=uniformity, canny_high_threshold=70.0)


def _snapshot(stats, dropped=0):
    return stats.snapshot(handover=HandoverCounters(put=10, taken=10 - dropped, dropped=dropped,
                                                    waiting=0),
                          sync=SyncCounters(left_received=10, right_received=11, pairs=10,
                                            right_unmatched=1),
                          sync_mode='exact')


def _levels(reports):
    return {r.task: r.level for r in reports}


def _stream(stats, clock, rate_hz, seconds, result=None, latency_ms=20.0):
    for _ in range(int(rate_hz * seconds)):
        clock.now += int(S / rate_hz)
        stats.left.tick()
        stats.right.tick()
        stats.pairs.tick()
        stats.processed(result or _result(), {'matching': 10.0, 'total': 25.0}, latency_ms,
                        0.03)


def test_healthy_node_is_ok_everywhere():
    clock = FakeClock()
    stats = NodeStats(window_s=2.0, clock=clock)
    stats.set_calibration('from camera_info: fx 700 px')
    _stream(stats, clock, 30.0, 3.0)
    reports = assess(_snapshot(stats), HealthLimits(expected_rate_hz=30.0))
    assert _levels(reports) == {'input': OK, 'output': OK, 'processing': OK, 'depth': OK,
                                'calibration': OK}
    processing = reports[2]
    assert float(processing.value('Latency p95 (ms)')) == pytest.approx(20.0)
    assert float(processing.value('Stage matching mean (ms)')) == pytest.approx(10.0)
    assert reports[0].value('Right images unmatched') == '1'


def test_low_rate_low_uniformity_and_few_matches_warn():
    clock = FakeClock()
    stats = NodeStats(window_s=2.0, clock=clock)
    stats.set_calibration('fixed')
    _stream(stats, clock, 10.0, 3.0, result=_result(matches=20, uniformity=30.0))
    reports = assess(_snapshot(stats, dropped=3),
                     HealthLimits(expected_rate_hz=30.0, min_matches=50,
                                  min_uniformity_percent=40.0))
    levels = _levels(reports)
    assert levels['input'] == WARN and levels['output'] == WARN and levels['depth'] == WARN
    assert 'uniformity 30.0 % below 40 %' in reports[3].message
    assert '20 matches, fewer than 50' in reports[3].message
    assert reports[1].value('Pairs dropped') == '3'


def test_stale_input_and_missing_calibration_are_errors():
    clock = FakeClock()
    stats = NodeStats(window_s=2.0, clock=clock)
    stats.set_calibration('', 'no CameraInfo received yet on left/camera_info')
    clock.now += 3 * S
    reports = assess(_snapshot(stats), HealthLimits(stale_timeout_s=2.0))
    assert _levels(reports)['input'] == ERROR
    assert 'no stereo pair received yet' in reports[0].message
    assert _levels(reports)['calibration'] == ERROR
    assert 'left/camera_info' in reports[4].message


def test_rejections_are_counted_by_cause_with_the_last_reason():
    stats = NodeStats(clock=FakeClock())
    stats.reject('image', "left image: unsupported image encoding 'bayer_rggb8'")
    stats.reject('size', 'left and right images differ in size')
    stats.reject('image', 'right image: image data has 3 bytes')
    report = assess(_snapshot(stats), HealthLimits())[0]
    assert report.value('Pairs rejected') == '3'
    assert report.value('Pairs rejected (image)') == '2'
    assert report.value('Pairs rejected (size)') == '1'
    assert report.value('Last error') == 'right image: image data has 3 bytes'


def test_late_stamps_warn_only_when_checked():
    clock = FakeClock()
    stats = NodeStats(window_s=2.0, clock=clock)
    for _ in range(5):
        stats.processed(_result(), {'total': 1.0}, 1.0, 5.0)
    assert 'after their stamps' in assess(_snapshot(stats),
                                          HealthLimits(max_stamp_age_s=1.0))[1].message
    assert 'after their stamps' not in assess(_snapshot(stats),
                                              HealthLimits(max_stamp_age_s=0.0))[1].message
