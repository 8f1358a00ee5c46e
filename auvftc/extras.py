"""The optional parts (pyproject extras) and the one-line error when one is missing.

A vehicle install (``pip install auvftc``) has none of them; each entry point that needs one
calls :func:`require` before it starts, so a missing extra ends the command with exit 2 and
``... needs the 'plot' extra (matplotlib is not installed): pip install 'auvftc[plot]'``
instead of a traceback (or, for ``sitl --plots``, with a warning: :func:`missing`).
"""

from __future__ import annotations

import importlib.util

from auvftc.errors import CommandError

# extra -> the modules it provides (import names), as pyproject.toml's optional-dependencies
EXTRAS: dict[str, tuple[str, ...]] = {
    "plot": ("matplotlib",),
    "campaign": ("distributed", "dask", "optuna"),
    "live": ("foxglove",),
}


def install_hint(extra: str) -> str:
    return f"pip install 'auvftc[{extra}]'"


def missing(extra: str) -> str | None:
    """The first module of ``extra`` that cannot be imported (None: all there)."""
    for name in EXTRAS[extra]:
        try:
            if importlib.util.find_spec(name) is None:
                return name
        except (ImportError, ValueError):
            return name
    return None


def message(extra: str, what: str) -> str:
    """``WHAT needs the 'EXTRA' extra (MODULE is not installed): pip install 'auvftc[EXTRA]'``."""
    return f"{what} needs the '{extra}' extra ({missing(extra)} is not installed): {install_hint(extra)}"


def require(extra: str, what: str) -> None:
    """CommandError (exit 2, one line naming the extra) unless ``extra`` is installed."""
    if missing(extra) is not None:
        raise CommandError(message(extra, what))
