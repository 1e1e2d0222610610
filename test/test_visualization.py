"""The pictures: the matches over the pair, depth with a scale, the uniformity grid."""

import numpy as np

from farm_stereo_depth.pipeline.result import Matches, Uniformity
from farm_stereo_depth.visualization import colorize_depth, draw_features, draw_matches


def _matches(left_xy, disparity):
    left_xy = np.asarray(left_xy, np.float32)
    disparity = np.asarray(disparity, np.float32)
    right_xy = left_xy - np.stack([disparity, np.zeros_like(disparity)], axis=1)
    depth = (84.0 / disparity).astype(np.float32)
    zeros = np.zeros_like(disparity)
    return Matches(left_xy, right_xy, disparity, depth, np.zeros((len(depth), 3), np.float32),
                   zeros, zeros)


def test_draw_matches_marks_both_points_of_every_match():
    left = np.zeros((60, 80, 3), np.uint8)
    right = np.zeros_like(left)
    m = _matches([[40, 20], [60, 50], [10, 5]], [10.0, 20.0, 3.0])
    picture = draw_matches(left, right, m, max_lines=0)
    assert picture.shape == (60, 160, 3)
    for (xl, yl), (xr, yr) in zip(m.left_xy, m.right_xy, strict=True):
        assert picture[int(yl), int(xl)].any()
        assert picture[int(yr), int(xr) + 80].any()
    assert not picture[30, 5].any()  # nothing drawn away from the matches


def test_draw_matches_of_no_match_is_the_pair():
    left = np.full((10, 12, 3), 7, np.uint8)
    picture = draw_matches(left, left, Matches.empty())
    assert np.array_equal(picture, np.hstack([left, left]))


def test_colorize_depth_leaves_unknown_black_and_adds_a_scale():
    depth = np.full((40, 50), np.nan, np.float32)
    depth[10:20, 10:20] = 3.0
    picture = colorize_depth(depth, min_m=1.0, max_m=5.0)
    assert picture.shape[0] > 40 and picture.shape[1] == 50
    assert not picture[0, 0].any() and picture[15, 15].any()


def test_draw_features_shows_the_points():
    image = np.zeros((50, 50, 3), np.uint8)
    points = np.array([[5, 5], [40, 45]], np.int32)
    counts = np.zeros((5, 5), np.int64)
    counts[0, 0] = counts[4, 4] = 1
    picture = draw_features(image, points, Uniformity(percent=20.0, block_counts=counts))
    assert tuple(picture[5, 5]) == (255, 255, 0)
