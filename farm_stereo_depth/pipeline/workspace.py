"""Reusable scratch arrays, so that a frame's large temporaries need no fresh memory.

A fresh multi-megabyte array is faulted in page by page when first written: on this project's
VM filling a new 16 MB array took ~1.9 ms, rewriting an existing one ~0.8 ms, and glibc hands
large blocks back to the kernel when they are freed, so a frame that allocates its big arrays
anew pays that every time. :class:`Workspace` keeps the pipeline's big per-image arrays (the
channel stack and sums, the coarse box maps) between frames, keyed by a name, a shape and a
dtype: the second frame of a size reuses the memory of the first. Nothing the pipeline returns
lives in a workspace; results are always fresh arrays, so a later frame can never change an
earlier result.

A workspace belongs to one :class:`~farm_stereo_depth.pipeline.StereoPipeline`; its two
threads use different names, and a pipeline processes one frame at a time.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import DTypeLike, NDArray

__all__ = ['Workspace']

_Key = tuple[str, tuple[int, ...], str]


class Workspace:
    """Named scratch arrays, allocated on first use and reused while the shape stays the same.

    Parameters
    ----------
    max_arrays : int
        Arrays kept at most; when a new key would pass it (image sizes keep changing), every
        array is dropped first, so memory stays bounded.

    """

    def __init__(self, max_arrays: int = 64) -> None:
        self._arrays: dict[_Key, NDArray[Any]] = {}
        self._max_arrays = max_arrays

    def array(self, name: str, shape: tuple[int, ...], dtype: DTypeLike,
              *, zero: bool = False) -> NDArray[Any]:
        """Return the scratch array ``name`` of ``shape`` and ``dtype``, contents left over.

        With ``zero`` the array is zero-filled when it is first made (its later contents are
        whatever the caller left in it).
        """
        key = (name, tuple(int(n) for n in shape), np.dtype(dtype).str)
        found = self._arrays.get(key)
        if found is None:
            if len(self._arrays) >= self._max_arrays:
                self._arrays.clear()
            found = np.zeros(key[1], dtype) if zero else np.empty(key[1], dtype)
            self._arrays[key] = found
        return found

    def clear(self) -> None:
        """Drop every array."""
        self._arrays.clear()

    @property
    def nbytes(self) -> int:
        """Bytes held."""
        return sum(a.nbytes for a in self._arrays.values())
