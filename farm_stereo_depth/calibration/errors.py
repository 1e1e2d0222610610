"""The exception of the calibration layer."""

__all__ = ['RigCalibrationError']


class RigCalibrationError(ValueError):
    """Calibration views, a board description or a camera_info file that cannot be used."""
