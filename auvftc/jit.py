"""The optional accelerator for offline code: ``@jit`` compiles a function with numba when the
``fast`` extra is installed, and returns it unchanged otherwise. One source either way: the
plain function is the implementation, numba only compiles it.

- Off when numba does not import or ``AUVFTC_NO_JIT`` is set (to anything but ``0``): the
  pure-Python path, bit for bit what the code computed before the accelerator existed.
- Off by default, too, in a process that called :func:`plain_by_default` before its first
  compiled function was defined: the SITL plant (``auvftc sim``), whose lockstep pace is set by
  the process wake-ups, not by the plant, so numba would only cost it start-up and memory
  (docs/performance.md). ``AUVFTC_NO_JIT=0`` compiles there too.
- Decided once per process, when first needed (the first ``@jit`` or a read of ``ENABLED``):
  importing this module does not import numba.
- Compiled code is cached on disk (numba's ``cache=True``): under ``NUMBA_CACHE_DIR`` when that
  is set, else next to the source in ``__pycache__`` when that is writable, else in the user's
  cache directory (``~/.cache/numba``). So a campaign's workers, and every run after the first,
  load the compiled plant instead of compiling it. With none writable it still runs, compiled
  in every process (a RuntimeWarning says so).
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
import json
import os
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

# the modules whose functions compiled code contains (tests/unit/test_jit.py checks every
# function given to jit comes from one of them)
SOURCES = ("auvftc.sim_bridge.kernel", "auvftc.service.core.model", "auvftc.service.core.thrusters")


_plain = False  # plain_by_default() was called
functions: list[Callable[..., Any]] = []  # every function given to jit, in order
compiled: list[Any] = []  # their dispatchers, when on (see :func:`stats`)
uncached: list[Callable[..., Any]] = []  # those without a writable cache directory


def _flag() -> str:
    return os.environ.get("AUVFTC_NO_JIT", "")


def _numba() -> Any:
    if _flag() not in ("", "0") or (_plain and _flag() != "0"):
        return None
    try:
        import numba
    except ImportError:
        return None
    return numba


def _decide() -> Any:
    """numba, or None for the plain path: decided on the first call, then module globals."""
    if "numba" not in globals():
        nb = _numba()
        globals().update(numba=nb, ENABLED=nb is not None)
    return globals()["numba"]


def __getattr__(name: str) -> Any:  # ``numba`` and ``ENABLED``, decided when first read
    if name in ("numba", "ENABLED"):
        _decide()
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def plain_by_default() -> bool:
    """This process runs the plain path unless ``AUVFTC_NO_JIT=0`` asks for numba; for a process
    the accelerator does not pay for (the SITL plant: ``auvftc sim``). No effect once the
    process has decided (a compiled function defined, ``ENABLED`` read). Returns ``ENABLED``."""
    global _plain
    if "numba" not in globals():
        _plain = True
    return _decide() is not None


def jit(fn: F) -> F:
    """``numba.njit(cache=True)(fn)`` (the cache keyed by :data:`SOURCES` too) when the
    accelerator is on, else ``fn`` itself. The pure function stays at ``.py_func``."""
    functions.append(fn)
    nb = _decide()
    if nb is None:
        return fn
    disp = nb.njit(fn)
    try:
        disp._cache = _cache_class()(fn)  # what enable_caching() sets, with the wider key
    except RuntimeError as exc:  # numba found no writable cache directory
        if not uncached:
            warnings.warn(f"auvftc: the compiled plant is not cached ({exc}): every process compiles it "
                          "(seconds); set NUMBA_CACHE_DIR to a writable directory", RuntimeWarning, stacklevel=2)
        uncached.append(fn)
    compiled.append(disp)
    return disp


def status() -> str:
    """``numba <version>``, or why the pure-Python path runs."""
    nb = _decide()
    if nb is not None:
        return f"numba {nb.__version__}"
    if _flag() not in ("", "0"):
        return "off (AUVFTC_NO_JIT)"
    if _plain and _flag() != "0":
        return "off (this process's default: AUVFTC_NO_JIT=0 compiles)"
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


WARM_UP = "auvftc.sim_bridge.vehicle:warm_up"  # calls every compiled function once, as the plant does

_PROBE = """
import importlib, json, sys, time
t0 = time.perf_counter()
from auvftc import jit
mod, _, name = sys.argv[1].partition(":")
warm_up = getattr(importlib.import_module(mod), name)
t1 = time.perf_counter()
warm_up()
t2 = time.perf_counter()
print(json.dumps({"enabled": jit.ENABLED, "import_s": t1 - t0, "first_call_s": t2 - t1, "stats": jit.stats()}))
"""


def start_times(warm_up: str = WARM_UP, timeout: float = 600.0) -> dict[str, Any]:
    """The accelerator's start-up costs, measured in two fresh processes sharing an empty cache
    (``NUMBA_CACHE_DIR`` set to a new directory, so the real cache is neither used nor touched):
    the first compiles (``compile_s``: the first call of every compiled function), the second
    loads from that cache (``cached_s``); ``import_s`` is importing numba and the compiled
    module. ``{"accelerator": status}`` alone when the accelerator is off.

    A second process that compiled anything instead of loading it raises RuntimeError."""
    if _decide() is None:
        return {"accelerator": status()}
    env = {k: v for k, v in os.environ.items() if k != "AUVFTC_NO_JIT"}
    runs = []
    with tempfile.TemporaryDirectory(prefix="auvftc-jit-") as cache:
        env["NUMBA_CACHE_DIR"] = cache
        for _ in range(2):
            p = subprocess.run([sys.executable, "-c", _PROBE, warm_up], env=env, capture_output=True, text=True,
                               timeout=timeout, check=False)
            if p.returncode != 0:
                raise RuntimeError(f"auvftc.jit.start_times: the probe failed: {p.stderr[-2000:]}")
            runs.append(json.loads(p.stdout.splitlines()[-1]))
    cold, warm = runs
    compiled_again = sorted(name for name, st in warm["stats"].items() if st["misses"])
    if compiled_again:
        raise RuntimeError(f"auvftc.jit.start_times: compiled again instead of loading from the cache: "
                           f"{', '.join(compiled_again)}")
    return {"accelerator": status(), "import_s": warm["import_s"], "compile_s": cold["first_call_s"],
            "cached_s": warm["first_call_s"], "functions": len(cold["stats"])}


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
