"""Whether compiled kernels are used, and the decorator that compiles them.

``FARM_STEREO_DEPTH_JIT=0`` (or ``false``, ``no``, ``off``) turns them off for the process;
without numba they are off. The decision is taken once, at import.
"""

from __future__ import annotations

from collections.abc import Callable
import os
from typing import Any, TypeVar, cast

__all__ = ['ENV_VAR', 'compiled', 'enabled', 'jit_status']

#: Environment variable that turns the compiled kernels off when set to 0.
ENV_VAR = 'FARM_STEREO_DEPTH_JIT'

F = TypeVar('F', bound=Callable[..., Any])

_OFF = ('0', 'false', 'no', 'off')


def _numba() -> tuple[Any, str]:
    if os.environ.get(ENV_VAR, '1').strip().lower() in _OFF:
        return None, f'off ({ENV_VAR}=0)'
    try:
        import numba
    except ImportError as error:  # pragma: no cover - depends on the install
        return None, f'off (numba is not installed: {error})'
    return numba, f'numba {numba.__version__}'


_NUMBA, _STATUS = _numba()


def enabled() -> bool:
    """Tell whether the compiled kernels are in use in this process."""
    return _NUMBA is not None


def jit_status() -> str:
    """One line saying which kernels run: 'numba X.Y.Z' or 'off (why)'."""
    return _STATUS


def compiled(func: F) -> F:
    """Compile ``func`` in nopython mode, without the interpreter lock, cached on disk.

    Without numba the function is returned as it is (and is then not meant to be called: the
    callers use the numpy reference instead, see :func:`enabled`).
    """
    if _NUMBA is None:
        return func
    return cast(F, _NUMBA.njit(cache=True, nogil=True, error_model='numpy')(func))
