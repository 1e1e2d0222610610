"""The node's accounting of pairs, and the rectification state in the calibration task."""

from farm_stereo_depth.ros.diagnostics import ERROR, OK
from farm_stereo_depth.ros.handover import HandoverCounters
from farm_stereo_depth.ros.health import HealthLimits, NodeStats, ResultSummary, assess
from farm_stereo_depth.ros.sync import SyncCounters

RESULT = ResultSummary(method='improved', left_points=10, right_points=10, initial_matches=9,
                       matches=8, energy_kept_ratio=0.9, uniformity_percent=60.0,
                       canny_high_threshold=70.0)


def _stats_with(received, processed, failed, rejected):
    stats = NodeStats()
    for _ in range(received):
        stats.pairs.tick()
    for _ in range(processed):
        stats.processed(RESULT, {'total': 5.0}, 10.0, 0.01)
    for _ in range(failed):
        stats.failed('boom')
    for cause, count in rejected.items():
        for _ in range(count):
            stats.reject(cause, f'{cause} reason')
    return stats


def _values(reports, task):
    (report,) = [r for r in reports if r.task == task]
    return report, dict(report.values)


def test_every_pair_received_is_accounted_for():
    # 20 received: 5 rejected (3 image, 2 calibration), 1 held, 14 handed over; of those 3
    # dropped, 1 waiting, 1 in progress, 8 processed, 1 failed.
    stats = _stats_with(20, 8, 1, {'image': 3, 'calibration': 2})
    stats.begin_job()
    snapshot = stats.snapshot(
        handover=HandoverCounters(put=14, taken=10, dropped=3, waiting=1),
        sync=SyncCounters(left_received=22, right_received=21, pairs=20, left_unmatched=1),
        sync_mode='exact', sync_waiting=(1, 1), held=1, held_released=2)
    assert snapshot.unaccounted == 0
    stats.end_job()
    reports = assess(snapshot, HealthLimits(expected_rate_hz=0.0))
    _, inputs = _values(reports, 'input')
    assert (inputs['Pairs held for calibration'], inputs['Left images waiting'],
            inputs['Pairs released after a calibration wait']) == ('1', '1', '2')
    _, outputs = _values(reports, 'output')
    assert (outputs['Pairs in progress'], outputs['Pairs waiting']) == ('1', '1')


def test_a_lost_pair_shows_as_unaccounted():
    stats = _stats_with(5, 3, 0, {})
    snapshot = stats.snapshot(handover=HandoverCounters(put=5, taken=3, dropped=1, waiting=0),
                              sync=SyncCounters(), sync_mode='exact')
    assert snapshot.unaccounted == 1


def test_a_rectification_error_is_a_calibration_error_until_a_pair_rectifies():
    stats = NodeStats()
    stats.set_calibration('from camera_info: fx 700 px')
    stats.set_rectify(True, 'camera K must be finite')
    snapshot = stats.snapshot(handover=HandoverCounters(0, 0, 0, 0), sync=SyncCounters(),
                              sync_mode='exact', rectify_builds=(1, 2))
    report, values = _values(assess(snapshot, HealthLimits()), 'calibration')
    assert report.level == ERROR and 'rectification failed: camera K must be finite' in \
        report.message
    assert (values['Rectify'], values['Rectify map builds left'],
            values['Rectify map builds right']) == ('on', '1', '2')
    stats.set_rectify(True, '')
    snapshot = stats.snapshot(handover=HandoverCounters(0, 0, 0, 0), sync=SyncCounters(),
                              sync_mode='exact')
    report, values = _values(assess(snapshot, HealthLimits()), 'calibration')
    assert report.level == OK and values['Rectify error'] == 'none'
