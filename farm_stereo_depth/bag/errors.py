"""The exception of the bag layer."""

__all__ = ['BagError']


class BagError(Exception):
    """A bag that cannot be read, written or played, or lacks what a tool needs.

    The message names the file and says what was wrong and what was expected; tools print it
    as one line and exit non-zero.
    """
