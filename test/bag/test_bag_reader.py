"""Reading bags: MCAP and sqlite3, sound, truncated and broken; writing them back."""

from __future__ import annotations

import pytest

from farm_stereo_depth.bag.errors import BagError
from farm_stereo_depth.bag.msgtypes import canonical_cdr, header_stamp_ns, message_class
from farm_stereo_depth.bag.reader import BagReader
from farm_stereo_depth.bag.writer import BagWriter, qos_profile

TOPICS = {'/left/image_rect/compressed', '/right/image_rect/compressed', '/left/camera_info',
          '/right/camera_info', '/left/depth_gt/compressed'}


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_reader_gives_topics_counts_and_stamps(stereo_bag, rig, storage):
    path = stereo_bag(storage=storage, frames=3, rate_hz=10.0)
    with BagReader(path) as bag:
        assert bag.storage == storage
        assert set(bag.topics) == TOPICS
        assert all(t.message_count == 3 for t in bag.topics.values())
        assert bag.message_count == 15
        assert bag.start_ns == rig.start_ns
        assert bag.duration_ns == 200_000_000
        assert bag.damaged is None
        stamps = [header_stamp_ns(m.data) for m in bag.messages(['/left/camera_info'])]
    assert stamps == [rig.start_ns, rig.start_ns + 100_000_000, rig.start_ns + 200_000_000]


def test_reader_names_missing_topics(stereo_bag):
    path = stereo_bag(frames=1)
    with BagReader(path) as bag, pytest.raises(BagError) as info:
        bag.require_topics(['/left/camera_info', '/nope', '/also_missing'])
    named = str(info.value).split('missing from the bag: ')[1].split(' (the bag has')[0]
    assert named == '/nope, /also_missing'


def test_reader_refuses_what_is_not_a_bag(tmp_path):
    with pytest.raises(BagError, match='no such bag'):
        BagReader(tmp_path / 'absent').open()
    (tmp_path / 'notes.txt').write_text('hello')
    with pytest.raises(BagError, match='not a bag'):
        BagReader(tmp_path / 'notes.txt').open()
    garbage = tmp_path / 'garbage.mcap'
    garbage.write_bytes(b'not an mcap file at all' * 10)
    with pytest.raises(BagError, match='garbage.mcap'):
        BagReader(garbage).open()
    broken = tmp_path / 'broken'
    broken.mkdir()
    (broken / 'metadata.yaml').write_text('rosbag2_bagfile_information: [unclosed')
    with pytest.raises(BagError, match='cannot read bag') as info:
        BagReader(broken).open()
    assert '\n' not in str(info.value)


def test_reader_reads_a_bag_without_metadata_from_its_one_mcap_file(stereo_bag):
    path = stereo_bag(frames=2)
    (path / 'metadata.yaml').unlink()
    with BagReader(path) as bag:
        assert bag.message_count == 10
        assert len(list(bag.messages())) == 10


def test_truncated_mcap_gives_every_message_before_the_fault(stereo_bag, tmp_path):
    path = stereo_bag(frames=20)  # about 2.3 MB: the writer closes a chunk every 1 MiB
    with BagReader(path) as bag:
        total = bag.message_count
    mcap = path / f'{path.name}.mcap'
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 3 // 4])
    with BagReader(path) as bag:
        assert bag.damaged is not None and 'cut short' in bag.damaged
        assert 0 < bag.message_count < total
        read = []
        with pytest.raises(BagError, match='truncated or corrupt') as info:
            for message in bag.messages():
                read.append(message)
    assert len(read) == bag.message_count
    assert str(path) in str(info.value)


def test_corrupt_sqlite3_bag_is_a_bag_error(stereo_bag):
    path = stereo_bag(storage='sqlite3', frames=3)
    db = path / f'{path.name}.db3'
    db.write_bytes(db.read_bytes()[:3000])
    with pytest.raises(BagError, match='sqlite3|database|malformed|cannot read'):
        with BagReader(path) as bag:
            list(bag.messages())


def test_writer_keeps_what_was_written_when_the_block_fails(tmp_path):
    from rclpy.serialization import serialize_message

    info_class = message_class('sensor_msgs/msg/CameraInfo')
    path = tmp_path / 'out'
    with pytest.raises(RuntimeError, match='boom'):
        with BagWriter(path) as writer:
            writer.add_topic('/info', 'sensor_msgs/msg/CameraInfo', [qos_profile(depth=3)])
            for index in range(4):
                msg = info_class()
                msg.header.stamp.sec = 100 + index
                writer.write('/info', serialize_message(msg), (100 + index) * 10**9)
            raise RuntimeError('boom')
    with BagReader(path) as bag:
        assert bag.topics['/info'].message_count == 4
        assert bag.topics['/info'].offered_qos[0].depth == 3
        assert [header_stamp_ns(m.data) // 10**9 for m in bag.messages()] == [100, 101, 102,
                                                                              103]
    from mcap.reader import make_reader

    with (path / 'out.mcap').open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics.message_count == 4


def test_writer_refuses_an_existing_path(tmp_path):
    (tmp_path / 'exists').mkdir()
    with pytest.raises(BagError, match='exists already'):
        BagWriter(tmp_path / 'exists').open()
    with pytest.raises(BagError, match='storage'):
        BagWriter(tmp_path / 'x', storage='rosbag1')


def test_canonical_cdr_zeroes_padding_and_keeps_the_message():
    from rclpy.serialization import deserialize_message, serialize_message

    info_class = message_class('sensor_msgs/msg/CameraInfo')
    msg = info_class()
    msg.header.frame_id = 'odd_length_name'  # leaves padding before the next field
    msg.width, msg.height = 640, 480
    data = serialize_message(msg)
    canonical = canonical_cdr(data, 'sensor_msgs/msg/CameraInfo')
    assert len(canonical) == len(data)
    assert canonical == canonical_cdr(canonical, 'sensor_msgs/msg/CameraInfo')
    back = deserialize_message(canonical, info_class)
    assert back.header.frame_id == 'odd_length_name' and (back.width, back.height) == (640, 480)


def test_header_stamp_of_cdr_bytes():
    from rclpy.serialization import serialize_message

    msg = message_class('sensor_msgs/msg/Image')()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_700_000_123, 456
    assert header_stamp_ns(serialize_message(msg)) == 1_700_000_123_000_000_456
    with pytest.raises(BagError, match='too short'):
        header_stamp_ns(b'\x00\x01\x00\x00')
    with pytest.raises(BagError, match='encapsulation'):
        header_stamp_ns(b'\x07\x07' + bytes(20))


def test_message_class_names_what_is_missing():
    assert message_class('sensor_msgs/msg/Image').__name__ == 'Image'
    with pytest.raises(BagError, match='not installed'):
        message_class('no_such_msgs/msg/Thing')
    with pytest.raises(BagError, match='package/msg/Name'):
        message_class('sensor_msgs/Image')
