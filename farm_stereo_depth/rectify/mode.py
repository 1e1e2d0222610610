"""The node's ``rectify`` setting: on, off, or decided by the names of the input topics."""

from __future__ import annotations

from .errors import RectifyError

__all__ = ['RECTIFY_MODES', 'rectify_enabled']

#: Values of the ``rectify`` parameter.
RECTIFY_MODES = ('true', 'false', 'auto')

_RAW_SUFFIX = 'image_raw'


def rectify_enabled(mode: str | bool, left_topic: str, right_topic: str) -> bool:
    """Whether a pair arriving on ``left_topic`` and ``right_topic`` is to be rectified.

    Parameters
    ----------
    mode : str or bool
        ``'true'`` / ``True`` (always), ``'false'`` / ``False`` (never, the input is already
        rectified) or ``'auto'``: rectify when both topics end in ``image_raw``, as
        ``left/image_raw`` and ``right/image_raw`` (after remapping) do.
    left_topic, right_topic : str
        Resolved names of the image topics.

    Raises
    ------
    RectifyError
        If ``mode`` is none of these.

    """
    if isinstance(mode, bool):
        return mode
    value = str(mode).strip().lower()
    if value == 'true':
        return True
    if value == 'false':
        return False
    if value == 'auto':
        return all(topic.rstrip('/').endswith(_RAW_SUFFIX) for topic in (left_topic, right_topic))
    msg = f'rectify must be one of {", ".join(RECTIFY_MODES)}, got {mode!r}'
    raise RectifyError(msg)
