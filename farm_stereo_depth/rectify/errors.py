"""The exception of the rectification layer."""

__all__ = ['RectifyError']


class RectifyError(ValueError):
    """A camera model or an image that cannot be undistorted and rectified."""
