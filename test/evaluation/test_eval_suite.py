"""The suite is shaped like the paper's 60 pairs, plus watery scenes on their own."""

from collections import Counter

from farm_stereo_depth.evaluation import paper_suite, quick_suite


def test_paper_suite_shape():
    suite = paper_suite()
    paper = [s for s in suite if s.group == 'paper']
    watery = [s for s in suite if s.group == 'watery']
    assert len(paper) == 60 and len(watery) >= 3
    assert Counter(s.road for s in paper) == {'straight': 30, 'curve': 18, 'ramp': 12}
    assert Counter(s.weather for s in paper) == {'sunny': 20, 'partly_cloudy': 20, 'cloudy': 20}
    assert all(s.weather == 'watery' for s in watery)
    assert {s.road for s in watery} == {'straight', 'curve', 'ramp'}
    assert len({s.name for s in suite}) == len(suite)
    assert len({s.spec.seed for s in suite}) == len(suite)
    assert paper_suite() == suite   # deterministic


def test_quick_suite_is_small_and_covers_the_shapes():
    suite = quick_suite()
    assert 2 <= len(suite) <= 6
    assert {s.road for s in suite} == {'straight', 'curve', 'ramp'}
    assert any(s.group == 'watery' for s in suite)
