"""Video sources that fail and come back, and pair grabbing, with fake and real captures."""

import cv2
import numpy as np
import pytest

from farm_stereo_depth.ros.capture.config import BridgeConfig, param_decls
from farm_stereo_depth.ros.capture.errors import CaptureError
from farm_stereo_depth.ros.capture.grabber import StereoGrabber, split_side_by_side
from farm_stereo_depth.ros.capture.sources import Backoff, VideoSource, open_capture, parse_device


class FakeClock:
    def __init__(self):
        self.now_s = 100.0

    def __call__(self):
        return self.now_s

    def ns(self):
        return int(self.now_s * 1e9)


class FakeCapture:
    """A camera that delivers numbered frames until ``fail_after`` grabs."""

    def __init__(self, world, value):
        self.world = world
        self.value = value
        self.grabs = 0
        self.released = False

    def isOpened(self):  # noqa: N802 - OpenCV's name
        return True

    def grab(self):
        self.grabs += 1
        self.world['clock'].now_s += 0.001
        return self.world['alive'] and self.grabs <= self.world.get('fail_after', 10 ** 9)

    def retrieve(self):
        return True, np.full((4, 6, 3), self.value, np.uint8)

    def release(self):
        self.released = True


def make_factory(world, value):
    def factory(device, settings):
        world['opens'] += 1
        if not world['present']:
            return None
        world['capture'] = FakeCapture(world, value)
        return world['capture']
    return factory


def make_source(world, value, clock):
    return VideoSource(f'/dev/video{value}', factory=make_factory(world, value),
                       backoff=Backoff(0.5, 2.0), clock=clock)


def test_backoff_doubles_up_to_its_limit_and_resets():
    backoff = Backoff(0.5, 3.0)
    assert [backoff.next_delay_s() for _ in range(5)] == [0.5, 1.0, 2.0, 3.0, 3.0]
    backoff.reset()
    assert backoff.next_delay_s() == 0.5
    with pytest.raises(CaptureError, match='initial_s <= max_s'):
        Backoff(2.0, 1.0)


def test_device_entries():
    assert parse_device('0') == 0
    assert parse_device(' /dev/video2 ') == '/dev/video2'
    assert parse_device('rec/left.avi') == 'rec/left.avi'
    with pytest.raises(CaptureError, match='V4L2 index'):
        parse_device('  ')


def test_a_lost_device_is_reopened_with_backoff_and_comes_back():
    clock = FakeClock()
    world = {'alive': True, 'present': True, 'opens': 0, 'clock': clock}
    left = make_source(world, 10, clock)
    right_world = {'alive': True, 'present': True, 'opens': 0, 'clock': clock}
    right = make_source(right_world, 20, clock)
    grabber = StereoGrabber([left, right], clock_ns=clock.ns)
    pair = grabber.grab_pair()
    assert pair is not None and pair.left[0, 0, 0] == 10 and pair.right[0, 0, 0] == 20
    assert pair.grab_skew_ns == 1_000_000

    world['alive'] = False  # unplugged
    world['present'] = False
    assert grabber.grab_pair() is None
    status = left.status()
    assert not status.is_open and status.losses == 1 and 'grab failed' in status.last_error
    assert world['capture'].released
    assert grabber.counts().failed_grabs == 1
    # Not due yet: no open attempt.
    opens = world['opens']
    assert grabber.grab_pair() is None and world['opens'] == opens
    delays = []
    for _ in range(3):
        delays.append(round(left.seconds_until_retry(), 3))
        clock.now_s += left.seconds_until_retry()
        assert grabber.grab_pair() is None
    assert delays == pytest.approx([0.5, 1.0, 2.0], abs=0.01)
    assert left.status().reopen_attempts == 3 and 'cannot open' in left.status().last_error

    world['present'] = True  # plugged back in
    world['alive'] = True
    clock.now_s += left.seconds_until_retry()
    pair = grabber.grab_pair()
    assert pair is not None
    assert left.status().is_open and left.status().reopen_attempts == 0
    assert grabber.counts().pairs == 2


def test_pairs_too_far_apart_are_dropped():
    clock = FakeClock()
    worlds = [{'alive': True, 'present': True, 'opens': 0, 'clock': clock} for _ in range(2)]
    sources = [make_source(w, v, clock) for w, v in zip(worlds, (1, 2), strict=True)]
    grabber = StereoGrabber(sources, max_grab_skew_ns=500_000, clock_ns=clock.ns)
    assert grabber.grab_pair() is None
    assert grabber.counts().skew_drops == 1 and grabber.counts().dropped == 1


def test_side_by_side_frames_split_into_halves():
    frame = np.arange(4 * 7 * 3, dtype=np.uint8).reshape(4, 7, 3)
    left, right = split_side_by_side(frame)
    assert left.shape == right.shape == (4, 3, 3)
    assert np.array_equal(left, frame[:, :3]) and np.array_equal(right, frame[:, 3:6])
    with pytest.raises(CaptureError):
        StereoGrabber([], side_by_side=True)


def write_video(path, values, size=(32, 24)):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), 10.0, size)
    assert writer.isOpened()
    for value in values:
        writer.write(np.full((size[1], size[0], 3), value, np.uint8))
    writer.release()


def test_video_files_loop_and_a_replaced_file_is_picked_up(tmp_path):
    path = tmp_path / 'left.avi'
    write_video(path, [50, 100])
    source = VideoSource(str(path))
    assert source.ensure_open()
    seen = []
    for _ in range(3):
        assert source.grab()
        seen.append(int(round(float(source.retrieve().mean()))))
    assert [abs(v - e) <= 2 for v, e in zip(seen, [50, 100, 50], strict=True)] == [True] * 3
    write_video(tmp_path / 'new.avi', [200, 200])
    (tmp_path / 'new.avi').replace(path)
    assert source.grab()  # the old file's second frame
    source.retrieve()
    assert source.grab()  # end of the old file: reopened, now the new one
    assert abs(float(source.retrieve().mean()) - 200) <= 2
    source.close()


def test_a_looping_file_never_looks_closed_while_it_reopens(tmp_path):
    # The capture bridge's status is taken on another thread: at the end of a file, while
    # the next pass opens, the source must still say it is open (it once said "gone").
    path = tmp_path / 'short.avi'
    write_video(path, [60])
    seen = []

    def factory(device, settings):
        seen.append(source.status().is_open)
        return open_capture(device, settings)

    source = VideoSource(str(path), factory=factory)
    assert source.ensure_open() and seen == [False]  # the first open: closed before it
    assert source.grab() and source.grab()  # the second grab ends the file: a reopen
    assert seen == [False, True] and source.status().is_open
    assert source.status().losses == 0
    source.close()


def test_a_video_file_that_appears_later_is_opened(tmp_path):
    path = tmp_path / 'late.avi'
    clock = FakeClock()
    source = VideoSource(str(path), backoff=Backoff(0.2, 0.2), clock=clock)
    assert not source.ensure_open()
    assert source.status().last_error.endswith('file not found')
    write_video(path, [90])
    assert not source.ensure_open()  # backoff not over
    clock.now_s += 0.2
    assert source.ensure_open() and source.grab()
    source.close()


def defaults(**changes):
    values = {decl.name: decl.default for decl in param_decls()}
    values.update(changes)
    return values


def test_bridge_config_checks_the_devices_and_values():
    config = BridgeConfig.from_values(defaults(devices=['0', '/dev/video1']))
    assert config.devices == (0, '/dev/video1')
    assert BridgeConfig.from_values(defaults(devices=['sbs.avi'], side_by_side=True)).devices == (
        'sbs.avi',)
    for changes, message in (
            ({'devices': ['a.avi']}, 'two devices are needed'),
            ({'devices': ['a', 'b'], 'side_by_side': True}, 'side_by_side: true takes one'),
            ({'encoding': 'yuv422'}, 'encoding must be one of rgb8, bgr8, mono8'),
            ({'fps': 0.0}, r'fps must be in \[0.1, 240\]'),
            ({'fourcc': 'MJPEG'}, 'fourcc must be 4 characters'),
            ({'reopen_max_delay_s': 0.1}, 'must not be below reopen_initial_delay_s')):
        with pytest.raises(CaptureError, match=message):
            BridgeConfig.from_values(defaults(**changes))


def snapshot(**changes):
    from farm_stereo_depth.ros.capture.grabber import GrabCounts
    from farm_stereo_depth.ros.capture.report import CalibrationNote, CaptureSnapshot
    from farm_stereo_depth.ros.capture.sources import SourceStatus
    from farm_stereo_depth.ros.diagnostics import StatsSummary

    open_source = SourceStatus('/dev/video0', True, 50, 0, 0, 0.0, '', (640, 480))
    values = {
        'sources': [open_source, open_source._replace(device='/dev/video1')],
        'source_names': ['left camera', 'right camera'], 'counts': GrabCounts(50, 0, 0),
        'dropped_in_window': 0, 'rate_hz': 24.8, 'target_fps': 25.0, 'window_s': 5.0,
        'skew_ms': StatsSummary(50, 1.2, 1.1, 2.0, 3.0),
        'calibration': [CalibrationNote('left', 'l.yaml', (640, 480), ''),
                        CalibrationNote('right', 'r.yaml', (640, 480), '')],
        'published_size': (640, 480)}
    values.update(changes)
    return CaptureSnapshot(**values)


def levels(reports):
    return {report.task: report.level for report in reports}


def test_diagnostics_levels():
    from farm_stereo_depth.ros.capture.report import CalibrationNote, capture_reports
    from farm_stereo_depth.ros.capture.sources import SourceStatus
    from farm_stereo_depth.ros.diagnostics import ERROR, OK, WARN

    assert levels(capture_reports(snapshot())) == {
        'left camera': OK, 'right camera': OK, 'capture': OK, 'calibration': OK}
    gone = SourceStatus('/dev/video1', False, 50, 1, 2, 1.5, 'cannot open /dev/video1', None)
    reports = capture_reports(snapshot(sources=[snapshot().sources[0], gone]))
    assert levels(reports)['right camera'] == ERROR and levels(reports)['capture'] == ERROR
    assert 'device gone, reopening (attempt 3)' in reports[1].message
    assert reports[1].value('reopen in (s)') == '1.5'
    reports = capture_reports(snapshot(dropped_in_window=3, rate_hz=10.0))
    assert levels(reports)['capture'] == WARN
    assert '3 grab(s) dropped' in reports[2].message and 'below half' in reports[2].message
    assert reports[2].value('grab skew mean (ms)') == '1.2'
    reports = capture_reports(snapshot(calibration=[
        CalibrationNote('left', 'l.yaml', (320, 240), ''),
        CalibrationNote('right', '', None, 'no camera_info_url given')]))
    assert levels(reports)['calibration'] == ERROR
    assert 'left calibration is for 320x240 images, the camera gives 640x480' in (
        reports[3].message)
