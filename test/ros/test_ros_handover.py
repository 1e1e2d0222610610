"""The callbacks-to-worker hand-over: newest wins, every item accounted, clean close."""

import threading

import pytest

from farm_stereo_depth.ros.handover import Handover


def test_newest_wins_with_one_slot():
    handover = Handover(1)
    assert handover.put('a') == []
    assert handover.put('b') == ['a']
    assert handover.put('c') == ['b']
    assert handover.get(0.0) == 'c'
    assert handover.get(0.0) is None
    c = handover.counters()
    assert (c.put, c.taken, c.dropped, c.waiting) == (3, 1, 2, 0)


def test_bound_of_several_keeps_order():
    handover = Handover(3)
    for item in range(5):
        handover.put(item)
    assert [handover.get(0.0) for _ in range(3)] == [2, 3, 4]
    assert handover.set_max_pending(1) == []
    for item in range(3):
        handover.put(item)
    assert handover.set_max_pending(1) == []
    assert handover.counters().dropped == 4


def test_shrinking_the_bound_drops_the_oldest():
    handover = Handover(4)
    for item in 'abcd':
        handover.put(item)
    assert handover.set_max_pending(2) == ['a', 'b']
    assert handover.counters().waiting == 2


def test_get_wakes_for_a_put_from_another_thread():
    handover = Handover(1)
    got = []
    worker = threading.Thread(target=lambda: got.append(handover.get(10.0)))
    worker.start()
    handover.put('pair')
    worker.join(10.0)
    assert not worker.is_alive()
    assert got == ['pair']


def test_close_wakes_a_waiting_get_and_refuses_more():
    handover = Handover(2)
    handover.put('waiting')
    assert handover.close() == ['waiting']
    got = []
    worker = threading.Thread(target=lambda: got.append(handover.get(10.0)))
    worker.start()
    worker.join(10.0)
    assert not worker.is_alive() and got == [None]
    assert handover.put('late') == ['late']
    c = handover.counters()
    assert c.put == c.taken + c.dropped + c.waiting


@pytest.mark.parametrize('bad', [0, -1, True])
def test_bad_bound_is_refused(bad):
    with pytest.raises(ValueError, match='max_pending'):
        Handover(bad)
