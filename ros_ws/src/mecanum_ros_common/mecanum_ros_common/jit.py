"""numba's ``njit`` where numba is installed (and not switched off), else a no-op decorator.

Pure (no rclpy): it lives here because every package of the suite may depend on this one, so the
dynamics kernels and the mocap scanner share it without the mocap bridge depending on the dynamics
package. The fallback runs the very same Python code, only slower; ``accelerated`` tells which.
"""

from __future__ import annotations

import os
from collections.abc import Callable


def _no_jit(*args, **kwargs):
    """``@njit`` and ``@njit(...)`` without numba: the function itself."""
    if args and callable(args[0]):
        return args[0]
    return lambda f: f


def jit_or_python(disable_variable: str) -> tuple[Callable, bool]:
    """(njit, accelerated): numba's njit, or the no-op fallback when numba is missing or the
    environment variable ``disable_variable`` is set (to test or measure the fallback)."""
    if os.environ.get(disable_variable):
        return _no_jit, False
    try:  # pragma: no cover - depends on the installation
        from numba import njit
    except ImportError:  # pragma: no cover
        return _no_jit, False
    return njit, True
