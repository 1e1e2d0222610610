"""Obstacles of known size on known roads, scenes where nothing may be found, and the grid."""

import math

import numpy as np
import pytest

from farm_stereo_depth.road import FREE, OBSTACLE, UNKNOWN, RoadParams, estimate_road
from farm_stereo_depth.road.obstacles import PolarGrid

from .conftest import CALIBRATION, Box, Road, depth_map, noisy

BOXES = (Box(6.0, 0.0, 0.6, 0.6, 1.7),     # a person on the track
         Box(11.0, -2.2, 0.15, 0.15, 1.2),  # a fence post at the verge
         Box(14.5, 1.5, 1.2, 1.2, 1.2),     # a bale
         Box(9.0, 3.0, 0.8, 0.5, 0.35))     # a low box, just above the height


def _match(found, box):
    near = [o for o in found if abs(o.left_m - box.left_m) < 0.5
            and abs(o.forward_m - box.forward_m) < 0.5 + 0.5 * box.depth_m]
    assert len(near) == 1, f'{box}: {found}'
    return near[0]


@pytest.mark.parametrize('sigma_px', [0.0, 0.1])
def test_obstacles_of_known_size(sigma_px):
    depth = depth_map(Road(boxes=BOXES))
    if sigma_px:
        depth = noisy(depth, sigma_px=sigma_px, holes=0.1, seed=2)
    result = estimate_road(depth, CALIBRATION)
    assert len(result.obstacles) == len(BOXES), result.obstacles
    for box in BOXES:
        found = _match(result.obstacles, box)
        distance = math.hypot(box.forward_m, box.left_m)
        tolerance = max(0.25, 0.03 * distance)
        # What is seen of it: its front face, and its top when the camera looks down on it;
        # the middle of that lies between the face and the footprint's centre.
        face = box.forward_m - 0.5 * box.depth_m
        assert face - tolerance <= found.forward_m <= box.forward_m + tolerance
        assert found.left_m == pytest.approx(box.left_m, abs=tolerance)
        assert found.height_m == pytest.approx(box.height_m, abs=0.05 + 0.01 * distance)
        assert found.width_m == pytest.approx(box.width_m, abs=0.1 + 0.01 * distance)
        assert found.distance_m == pytest.approx(
            math.hypot(box.forward_m - 0.5 * box.depth_m, box.left_m), abs=tolerance)
        assert found.pixels >= 60
        x0, y0, x1, y1 = found.bbox_px
        assert 0 <= x0 < x1 < 640 and 0 <= y0 < y1 < 480
    # Numbered by distance.
    assert [o.id for o in result.obstacles] == list(range(1, len(BOXES) + 1))
    assert [o.distance_m for o in result.obstacles] == sorted(o.distance_m
                                                               for o in result.obstacles)


def test_an_obstacle_on_a_ramp_is_measured_from_the_ramp():
    box = Box(15.0, 0.0, 1.0, 0.5, 0.8)
    result = estimate_road(depth_map(Road(knee_m=8.0, curve_m=4.0, grade_deg=6.0,
                                          boxes=(box,))), CALIBRATION)
    assert len(result.obstacles) == 1
    assert result.obstacles[0].height_m == pytest.approx(0.8, abs=0.1)


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_nothing_is_found_on_an_empty_rutted_road(seed):
    # Ruts 8 cm deep and a ridge 12 cm high, noise and holes: no obstacle, ever.
    road = Road(ruts_m=0.08, ridge_m=0.12, pitch_deg=11.0 + seed, roll_deg=seed - 1.0)
    depth = noisy(depth_map(road), sigma_px=0.1 + 0.05 * seed, holes=0.3, seed=seed)
    result = estimate_road(depth, CALIBRATION)
    assert result.fit_ok
    assert result.obstacles == ()
    assert not (result.grid.cells == OBSTACLE).any()


def test_below_the_height_is_no_obstacle():
    low = Box(7.0, 0.5, 1.0, 1.0, 0.15)
    result = estimate_road(depth_map(Road(boxes=(low,))), CALIBRATION)
    assert result.obstacles == ()
    higher = RoadParams(obstacle_min_height_m=0.1)
    assert len(estimate_road(depth_map(Road(boxes=(low,))), CALIBRATION,
                             higher).obstacles) == 1


def test_what_floats_above_the_road_is_no_obstacle():
    # A depth patch 1 m above the road 5 m ahead, with the road seen below it: a branch
    # overhead, or a wrong depth near the horizon.
    depth = depth_map(Road())
    depth[150:175, 300:360] = 5.0
    assert estimate_road(depth, CALIBRATION).obstacles == ()


def test_grid_free_obstacle_and_unknown():
    box = Box(8.0, 0.0, 1.0, 0.5, 1.0)
    params = RoadParams()
    result = estimate_road(depth_map(Road(boxes=(box,))), CALIBRATION, params)
    grid = result.grid
    rows, columns = grid.cells.shape
    assert columns == round(params.road_max_range_m / params.road_grid_cell_m)
    assert rows == round(params.road_grid_width_m / params.road_grid_cell_m)
    assert set(np.unique(grid.cells)) <= {FREE, OBSTACLE, UNKNOWN}

    def cell(forward_m, left_m):
        return grid.cells[int((left_m - grid.origin_left_m) / grid.cell_m),
                          int((forward_m - grid.origin_forward_m) / grid.cell_m)]

    assert cell(5.0, 0.0) == FREE  # the road before the box
    assert cell(7.78, 0.0) == OBSTACLE  # its face
    assert cell(12.0, 0.0) == UNKNOWN  # hidden behind it
    assert cell(1.0, 0.0) == UNKNOWN  # under the camera's view
    assert cell(10.0, 9.5) == UNKNOWN  # outside the view
    assert cell(12.0, 2.0) == FREE  # beside it



def test_ruts_and_ridge_are_free():
    # Ruts 6 cm deep and a ridge 20 cm high are road a vehicle drives on, not unknown ground.
    result = estimate_road(noisy(depth_map(Road(ruts_m=0.06, ridge_m=0.2)), sigma_px=0.1,
                                 holes=0.1, seed=4), CALIBRATION, RoadParams())
    grid = result.grid
    forward = (np.arange(grid.cells.shape[1]) + 0.5) * grid.cell_m + grid.origin_forward_m
    left = (np.arange(grid.cells.shape[0]) + 0.5) * grid.cell_m + grid.origin_left_m
    track = grid.cells[np.abs(left) < 1.2][:, (forward > 4.0) & (forward < 12.0)]
    assert (track == OBSTACLE).sum() == 0
    assert (track == FREE).mean() > 0.8  # holes in a tenth of the map are unknown

def test_range_bins_grow_with_range():
    grid = PolarGrid(focal_baseline_px_m=84.0, disparity_bin_px=0.5, tan_bin=8 / 700,
                     max_tan=0.5, max_range_m=20.0)
    ranges = np.linspace(0.5, 20.0, 2000)
    bins = grid.range_bin(ranges)
    assert (np.diff(bins) >= 0).all()
    widths = [np.ptp(ranges[bins == b]) for b in np.unique(bins)[1:-1]]
    assert min(widths) == pytest.approx(0.3, abs=0.02)
    # Beyond the switch each bin spans half a pixel of disparity: Z^2 * 0.5 / (f B).
    far = ranges[bins == bins[-2]]
    assert np.ptp(far) == pytest.approx(far.mean() ** 2 * 0.5 / 84.0, rel=0.15)
    shifted = grid.range_bin(ranges, shifted=True)
    assert ((shifted - bins) >= 0).all() and ((shifted - bins) <= 1).all()


def _rows_at_depth(depth, column, depth_m):
    """Return the row of ``column`` whose depth is nearest ``depth_m``."""
    values = depth[:, column]
    return int(np.nanargmin(np.abs(values - depth_m)))


def test_a_smear_as_tall_as_the_matching_window_is_no_obstacle():
    # 14 m ahead, a window's smear: 16 rows above one road row take its depth, a face of
    # 16 * 14 / 700 = 0.32 m, over the 0.25 m height; its points (every second row) span 14
    # rows, fewer than the 15 px window.
    depth = depth_map(Road())
    bottom = _rows_at_depth(depth, 320, 14.0)
    smeared = depth.copy()
    smeared[bottom - 16:bottom, 280:360] = depth[bottom, 280:360]
    assert estimate_road(smeared, CALIBRATION).obstacles == ()
    # The same smear with the rows' test off is found: the test above is what keeps it out.
    off = RoadParams(obstacle_min_face_px=0.0)
    assert len(estimate_road(smeared, CALIBRATION, off).obstacles) == 1
    # A real box as low, half as far, spans 32 rows and is found.
    box = Box(7.0, 0.0, 1.0, 0.5, 0.32)
    assert len(estimate_road(depth_map(Road(boxes=(box,))), CALIBRATION).obstacles) == 1
    # And at 14 m a box taller than the window is found too.
    far = Box(14.0, 0.0, 1.0, 0.5, 0.45)
    assert len(estimate_road(depth_map(Road(boxes=(far,))), CALIBRATION).obstacles) == 1
