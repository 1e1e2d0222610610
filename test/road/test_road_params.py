"""Road parameters: defaults, ranges, consistency, and clear errors for bad values."""

import pytest

from farm_stereo_depth.pipeline import ParameterError, parameter_specs
from farm_stereo_depth.road import RoadParameterError, RoadParams, road_parameter_specs
from farm_stereo_depth.ros.node_params import node_param_specs


def test_defaults_of_the_issue():
    p = RoadParams()
    assert p.obstacle_min_height_m == 0.25
    assert p.road_max_range_m == 20.0
    assert p.road_grid_cell_m == 0.1
    assert RoadParams.from_mapping(p.to_dict()) == p


def test_every_parameter_has_a_description_and_a_range():
    for spec in road_parameter_specs():
        assert spec.doc
        assert spec.name.startswith(('road', 'obstacle_'))
        if spec.type in (int, float):
            assert spec.low is not None and spec.high is not None
            assert spec.low <= spec.default <= spec.high


def test_names_do_not_clash_with_the_pipeline_or_the_node():
    road = {s.name for s in road_parameter_specs()}
    assert not road & {s.name for s in parameter_specs()}
    assert not road & {s.name for s in node_param_specs()}


@pytest.mark.parametrize(('changes', 'match'), [
    ({'obstacle_min_height_m': 0.0}, 'obstacle_min_height_m must be >= 0.05'),
    ({'obstacle_min_height_m': -1.0}, 'obstacle_min_height_m must be >= 0.05'),
    ({'road_max_range_m': 1000.0}, 'road_max_range_m must be <= 100'),
    ({'road_grid_cell_m': 0.0}, 'road_grid_cell_m must be >= 0.02'),
    ({'road_sample_stride_px': 0}, 'road_sample_stride_px must be >= 1'),
    ({'road_sample_stride_px': 2.5}, 'road_sample_stride_px must be of type int'),
    ({'road_smoothing_s': float('nan')}, 'road_smoothing_s must be finite'),
    ({'road': 'yes'}, 'road must be of type bool'),
    ({'obstacle_min_pixels': True}, 'obstacle_min_pixels must be of type int'),
    ({'obstacle_min_face_px': -1.0}, 'obstacle_min_face_px must be >= 0'),
    ({'obstacle_min_face_px': 500.0}, 'obstacle_min_face_px must be <= 200'),
    ({'road_fit_range_m': 30.0}, 'road_fit_range_m .* must not exceed road_max_range_m'),
    ({'obstacle_min_height_m': 2.0, 'obstacle_max_height_m': 1.0},
     'obstacle_min_height_m .* must be below obstacle_max_height_m'),
    ({'road_grid_cell_m': 0.02, 'road_grid_width_m': 200.0, 'road_max_range_m': 100.0},
     'cells, more than'),
    ({'road_no_such_thing': 1.0}, 'unknown road parameter'),
])
def test_bad_values_are_refused_with_the_reason(changes, match):
    with pytest.raises(RoadParameterError, match=match):
        RoadParams().with_changes(**changes)


def test_a_road_error_is_a_parameter_error_too():
    with pytest.raises(ParameterError):
        RoadParams(obstacle_min_height_m=-1.0)
    with pytest.raises(ValueError):
        RoadParams.from_mapping({'obstacle_min_pixels': 'many'})
