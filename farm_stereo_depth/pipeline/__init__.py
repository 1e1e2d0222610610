"""The improved-SIFT stereo depth pipeline of Yao et al., without ROS.

One call, :func:`compute_depth` (or :meth:`StereoPipeline.process`, which keeps state between
frames), takes a rectified pair and a :class:`Calibration` and returns a
:class:`PipelineResult`. Nothing under this package imports ROS.
"""

from .calibration import Calibration
from .errors import CalibrationError, ImageError, ParameterError, PipelineError
from .params import METHODS, ParamSpec, PipelineParams, parameter_specs
from .result import Matches, PipelineResult, Uniformity
from .run import StereoPipeline, compute_depth

__all__ = [
    'METHODS',
    'Calibration',
    'CalibrationError',
    'ImageError',
    'Matches',
    'ParamSpec',
    'ParameterError',
    'PipelineError',
    'PipelineParams',
    'PipelineResult',
    'StereoPipeline',
    'Uniformity',
    'compute_depth',
    'parameter_specs',
]
