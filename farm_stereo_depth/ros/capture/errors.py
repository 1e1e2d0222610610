"""The exception of the capture bridge."""

__all__ = ['CaptureError']


class CaptureError(ValueError):
    """A capture bridge setting that cannot be used (device list, size, rate, encoding)."""
