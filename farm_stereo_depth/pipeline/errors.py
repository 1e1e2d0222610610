"""The exceptions of the pipeline layer."""

__all__ = ['CalibrationError', 'ImageError', 'ParameterError', 'PipelineError']


class PipelineError(Exception):
    """Base of every error the pipeline raises on bad input."""


class CalibrationError(PipelineError, ValueError):
    """A calibration that is not finite and positive."""


class ParameterError(PipelineError, ValueError):
    """A pipeline parameter out of its range or of the wrong type."""


class ImageError(PipelineError, ValueError):
    """An image pair the pipeline cannot work on (shape, dtype, size mismatch)."""
