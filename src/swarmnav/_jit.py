"""How the compiled kernels are compiled: one place for numba's options, and twin kernels.

A loop over robots that pays for threads at 10^4 robots costs more than it saves at 50: waking
the thread pool takes microseconds, and on a busy machine a thread that is not scheduled at
once stalls the whole step. So every parallel kernel is compiled twice from the same Python
source: ``parallel_kernel`` (``numba.prange`` runs on the thread pool) and ``serial_kernel``
(``numba.prange`` is a plain ``range``). The two run the same arithmetic in the same order
(no kernel reduces floats across a ``prange``), so they give the same bits; the engine picks one
by the number of robots.

numba's on-disk cache keys a function by its own file only: a cached function whose callee in
another file changed is loaded as it was compiled, with the old callee inlined or linked in
(after a checkout this has crashed). So every swarmnav kernel is cached under a key of all the
package's kernel sources (``kernel_sources_key``): ``KernelSourcesLocator`` puts its cache in
a directory named by that key, inside the one numba would have chosen, and stamps its index
with it, so a change to any kernel file recompiles every kernel once, and another checkout's
kernels never load. Every module that compiles kernels imports this one first (tested).
Saves into those directories hold a file lock (``locked_save``), so that processes compiling
the same kernels at once do not corrupt them, and a kernel is compiled under a lock of its own
(``locked_compile``), so that a process needing a kernel another is compiling waits for it and
loads it rather than compiling it again.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
from numba.core import caching, sigutils
from numba.core.compiler_lock import global_compiler_lock
from numba.core.dispatcher import Dispatcher

try:
    import fcntl
except ImportError:  # (not POSIX: numba's saves as they are)
    fcntl = None  # type: ignore[assignment]

#: The package's root: its kernels are cached by ``KernelSourcesLocator``.
PACKAGE = Path(__file__).resolve().parent
#: What makes a source file a kernel source: it compiles functions, or it is this module.
_KERNEL_SOURCE = re.compile(rb"njit|swarmnav\._jit|from swarmnav import _jit")


def kernel_sources_key(root: Path = PACKAGE) -> str:
    """A hash of every kernel source under ``root`` (its path and contents): the ``.py`` files
    that compile functions with numba, and this one."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        data = path.read_bytes()
        if _KERNEL_SOURCE.search(data):
            h.update(path.relative_to(root).as_posix().encode() + b"\0")
            h.update(hashlib.sha256(data).digest())
    return h.hexdigest()[:20]


@functools.cache
def _key() -> str:
    return kernel_sources_key()


#: numba's own locators, in its order: where a kernel's keyed directory goes.
_NUMBA_LOCATORS = list(caching.CacheImpl._locator_classes)


class KernelSourcesLocator(caching._CacheLocator):
    """numba's cache locator for swarmnav's kernels (see the module): the directory numba's
    own locator would choose, then ``swarmnav-kernels-KEY``; the index stamped with KEY."""

    def __init__(self, inner: caching._CacheLocator, key: str) -> None:
        self._inner = inner
        self.key = key

    def get_cache_path(self) -> str:
        return os.path.join(self._inner.get_cache_path(), f"swarmnav-kernels-{self.key}")

    def get_source_stamp(self) -> Any:
        return self.key

    def get_disambiguator(self) -> str:
        return self._inner.get_disambiguator()

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> KernelSourcesLocator | None:
        try:
            path = Path(py_file).resolve()
        except OSError:
            return None
        if PACKAGE not in path.parents:
            return None
        for base in _NUMBA_LOCATORS:
            inner = base.from_function(py_func, py_file)
            if inner is None:
                continue
            self = cls(inner, _key())
            try:
                self.ensure_cache_path()
            except OSError:
                continue
            return self
        return None


if KernelSourcesLocator not in caching.CacheImpl._locator_classes:
    caching.CacheImpl._locator_classes.insert(0, KernelSourcesLocator)


#: The name of the lock file in a keyed cache directory (see ``locked_save``).
LOCK_NAME = ".lock"
_unlocked_save = getattr(caching.IndexDataCacheFile.save, "__wrapped__",
                         caching.IndexDataCacheFile.save)  # fmt: skip


@functools.wraps(_unlocked_save)
def locked_save(self: caching.IndexDataCacheFile, key: Any, data: Any) -> None:
    """numba's ``IndexDataCacheFile.save``, under an exclusive lock of the cache directory when
    it is one of swarmnav's keyed directories.

    numba reads a function's index, picks the first data file name the index does not use,
    then writes the index and the data, with no lock: two processes compiling two signatures
    of one kernel at once both pick ``.1.nbc``; one index entry is lost and the other may name
    the other signature's machine code, which crashes when loaded. Under the lock each save
    reads the index the last one wrote. (Other caches are left as numba makes them.)"""
    path = self._cache_path
    if fcntl is None or not os.path.basename(path).startswith("swarmnav-kernels-"):
        _unlocked_save(self, key, data)
        return
    fd = os.open(os.path.join(path, LOCK_NAME), os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        _unlocked_save(self, key, data)
    finally:
        os.close(fd)  # (releases the lock)


caching.IndexDataCacheFile.save = locked_save


def _compile_lock_path(dispatcher: Any) -> str | None:
    # A swarmnav kernel's lock file beside its cache index, else None (not ours, not cached).
    impl = getattr(getattr(dispatcher, "_cache", None), "_impl", None)
    cache_file = getattr(dispatcher._cache, "_cache_file", None)
    if not isinstance(getattr(impl, "locator", None), KernelSourcesLocator) or cache_file is None:
        return None
    return os.path.join(cache_file._cache_path, cache_file._index_name + ".compile.lock")


_unlocked_compile = getattr(Dispatcher.compile, "__wrapped__", Dispatcher.compile)
#: The compile locks this process holds (under numba's compiler lock): a kernel compiled again
#: within its own compilation does not wait for itself.
_held: set[str] = set()


@functools.wraps(_unlocked_compile)
def locked_compile(self: Dispatcher, sig: Any) -> Any:
    """numba's ``Dispatcher.compile`` for a swarmnav kernel not yet compiled for ``sig`` in this
    process, under an exclusive lock of that kernel's cache entry.

    Two processes that need the same kernel on a cold cache (a sweep's workers, the test
    suite's) would each compile it, a minute or more for the engine's. With the lock the second
    waits for the first and loads what it saved. Taken inside numba's compiler lock (one
    compilation at a time in a process), and kernel by kernel down the call graph, which has
    no cycle: no two processes wait for each other."""
    path = _compile_lock_path(self) if fcntl is not None else None
    if path is None:
        return _unlocked_compile(self, sig)
    with global_compiler_lock:
        args, _ = sigutils.normalize_signature(sig)
        if path in _held or self.overloads.get(tuple(args)) is not None:
            return _unlocked_compile(self, sig)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            _held.add(path)
            try:
                return _unlocked_compile(self, sig)
            finally:
                _held.discard(path)
        finally:
            os.close(fd)


Dispatcher.compile = locked_compile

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


def serial_kernel(func: Callable[..., Any], callees: dict[str, Any] | None = None) -> Any:
    """The serial twin of a parallel kernel: the same source compiled without threads.

    The function is copied under another qualified name so that numba's on-disk cache keeps
    the two compilations apart. ``callees`` rebinds global names for the twin alone (a parallel
    kernel it calls, say, to that kernel's own serial twin).
    """
    glob = func.__globals__ if callees is None else {**func.__globals__, **callees}
    twin = types.FunctionType(
        func.__code__, glob, func.__name__ + "_serial", func.__defaults__, func.__closure__
    )
    twin.__qualname__ = func.__qualname__ + "_serial"
    twin.__module__ = func.__module__
    twin.__doc__ = func.__doc__
    return numba.njit(**OPTIONS)(twin)
