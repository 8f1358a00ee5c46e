"""The optional accelerator for offline code: ``@jit`` compiles a function with numba when the
``fast`` extra is installed, and returns it unchanged otherwise. One source either way: the
plain function is the implementation, numba only compiles it.

- Off when numba does not import or ``AUVFTC_NO_JIT`` is set (to anything but ``0``): the
  pure-Python path, bit for bit what the code computed before the accelerator existed.
- Compiled code is cached on disk (numba's ``cache=True``): next to the source in
  ``__pycache__`` when that is writable, else in the user's cache directory
  (``~/.cache/numba``), or under ``NUMBA_CACHE_DIR`` when that is set. So a campaign's
  workers, and every run after the first, load the compiled plant instead of compiling it.
- numba keys a cache entry by the compiled function's own file, not by the files of the
  functions it calls. The plant calls the vessel equations of service/core/model.py, so here
  every entry is also keyed by the digest of all of :data:`SOURCES`: an edit to any of them
  recompiles.

Only offline code uses this (sim_bridge/kernel.py): service/core never imports it, so the
vehicle's install and the control step do not depend on numba.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

# the modules whose functions compiled code contains (tests/unit/test_jit.py checks every
# function given to jit comes from one of them)
SOURCES = ("auvftc.sim_bridge.kernel", "auvftc.service.core.model", "auvftc.service.core.thrusters")


def _numba() -> Any:
    if os.environ.get("AUVFTC_NO_JIT", "") not in ("", "0"):
        return None
    try:
        import numba
    except ImportError:
        return None
    return numba


numba = _numba()
ENABLED = numba is not None
compiled: list[Any] = []  # every dispatcher jit made, in order (see :func:`stats`)


def jit(fn: F) -> F:
    """``numba.njit(cache=True)(fn)`` (the cache keyed by :data:`SOURCES` too) when the
    accelerator is on, else ``fn`` itself. The pure function stays at ``.py_func``."""
    if not ENABLED:
        return fn
    disp = numba.njit(fn)
    disp._cache = _cache_class()(fn)  # what enable_caching() sets, with the wider key
    compiled.append(disp)
    return disp


def status() -> str:
    """``numba <version>``, or why the pure-Python path runs."""
    if ENABLED:
        return f"numba {numba.__version__}"
    if os.environ.get("AUVFTC_NO_JIT", "") not in ("", "0"):
        return "off (AUVFTC_NO_JIT)"
    return "off (numba not installed: pip install 'auvftc[fast]')"


def stats() -> dict[str, dict[str, int | str]]:
    """Per compiled function: where its cache lives, how many signatures were loaded from it
    (hits) and how many were compiled (misses), in this process."""
    return {d.py_func.__qualname__: {"cache": d.stats.cache_path, "hits": sum(d.stats.cache_hits.values()),
                                     "misses": sum(d.stats.cache_misses.values())} for d in compiled}


def sources_digest() -> str:
    """sha256 over the source files of :data:`SOURCES` (read, not imported)."""
    h = hashlib.sha256()
    for name in SOURCES:
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            raise ImportError(f"auvftc.jit: no source for {name}")
        with open(spec.origin, "rb") as f:
            h.update(f.read())
    return h.hexdigest()


def source_module(fn: Callable[..., Any]) -> str:
    """The module a function passed to :func:`jit` was defined in."""
    return inspect.getmodule(getattr(fn, "py_func", fn)).__name__


_CACHE: Any = None


def _cache_class() -> Any:
    global _CACHE
    if _CACHE is None:
        from numba.core.caching import FunctionCache

        digest = sources_digest()

        class SourcesCache(FunctionCache):
            """numba's function cache, its index key extended by the digest of SOURCES."""

            def _index_key(self, sig: Any, codegen: Any) -> tuple:
                return (*super()._index_key(sig, codegen), digest)

        _CACHE = SourcesCache
    return _CACHE
