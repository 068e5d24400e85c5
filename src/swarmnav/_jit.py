"""How the compiled kernels are compiled: one place for numba's options, and twin kernels.

A loop over robots that pays for threads at 10^4 robots costs more than it saves at 50: waking
the thread pool takes microseconds, and on a busy machine a thread that is not scheduled at
once stalls the whole step. So every parallel kernel is compiled twice from the same Python
source: ``parallel_kernel`` (``numba.prange`` runs on the thread pool) and ``serial_kernel``
(``numba.prange`` is a plain ``range``). The two run the same arithmetic in the same order
(no kernel reduces floats across a ``prange``), so they give the same bits; the engine picks one
by the number of robots.
"""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any

import numba

#: Options of every kernel: cached on disk, and NumPy's error model (a division by zero gives
#: inf or nan, as in NumPy, and the division carries no exception branch).
OPTIONS: dict[str, Any] = {"cache": True, "error_model": "numpy"}


def kernel(func: Callable[..., Any]) -> Any:
    """``numba.njit`` with the project's options (serial)."""
    return numba.njit(**OPTIONS)(func)


def inline_kernel(func: Callable[..., Any]) -> Any:
    """A small helper compiled into its callers (``inline="always"``)."""
    return numba.njit(inline="always", **OPTIONS)(func)


def parallel_kernel(func: Callable[..., Any]) -> Any:
    """``func`` compiled with ``parallel=True``: its ``numba.prange`` loops run on threads."""
    return numba.njit(parallel=True, **OPTIONS)(func)


def serial_kernel(func: Callable[..., Any]) -> Any:
    """The serial twin of a parallel kernel: the same source compiled without threads.

    The function is copied under another qualified name so that numba's on-disk cache keeps
    the two compilations apart.
    """
    twin = types.FunctionType(
        func.__code__, func.__globals__, func.__name__ + "_serial", func.__defaults__,
        func.__closure__,
    )  # fmt: skip
    twin.__qualname__ = func.__qualname__ + "_serial"
    twin.__module__ = func.__module__
    twin.__doc__ = func.__doc__
    return numba.njit(**OPTIONS)(twin)
