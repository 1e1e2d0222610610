"""The exception of the synthetic-scene layer."""

__all__ = ['SyntheticError']


class SyntheticError(ValueError):
    """A scene, rig or drive description the renderer cannot render (names the bad value)."""
