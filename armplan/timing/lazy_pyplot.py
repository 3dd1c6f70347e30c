"""toppra imports ``matplotlib.pyplot`` when it is imported (for debugging plots armplan never
asks it for): 0.25-0.4 s of CPU on the critical path of ``armplan plan``, whose plots are drawn
elsewhere (:mod:`armplan.io.plotpool`). :func:`defer_pyplot` puts a stand-in module under the
name ``matplotlib.pyplot``: importing it costs nothing, and the first use of any of its names
imports the real pyplot, replaces the stand-in with it and forwards the name, so code that
does plot (toppra's debugging helpers, :mod:`armplan.io.plots`) gets the real thing.
:func:`matplotlib_deferred` also stands in for the ``matplotlib`` package itself while toppra
is imported (that import alone took 0.15-0.2 s of CPU).
(:class:`importlib.util.LazyLoader` cannot do this on Python 3.11: the import statement itself
reads the module's ``__spec__``, which loads it.)
"""

from __future__ import annotations

import contextlib
import importlib
import sys
import types
from typing import Iterator

NAME = "matplotlib.pyplot"


class _DeferredPyplot(types.ModuleType):
    """Stands in for matplotlib.pyplot until one of its names is used."""

    def __getattr__(self, name: str):
        if name.startswith("__") and name.endswith("__"):
            raise AttributeError(name)
        return getattr(_real(), name)


def _real() -> types.ModuleType:
    mod = sys.modules.get(NAME)
    if isinstance(mod, _DeferredPyplot):
        del sys.modules[NAME]
        parent = sys.modules.get("matplotlib")
        if parent is not None and getattr(parent, "pyplot", None) is mod:
            delattr(parent, "pyplot")
        mod = importlib.import_module(NAME)
    return mod


def defer_pyplot() -> None:
    """Make the next ``import matplotlib.pyplot`` cheap (no-op if it is imported already)."""
    if NAME in sys.modules:
        return
    stub = _DeferredPyplot(NAME, "stand-in for matplotlib.pyplot until first use")
    stub.__spec__ = None
    sys.modules[NAME] = stub


PACKAGE = "matplotlib"


class _DeferredPackage(types.ModuleType):
    """Stands in for the ``matplotlib`` package while toppra is imported: ``import
    matplotlib.pyplot as plt`` imports the package first (0.15-0.2 s of CPU: PIL, pyparsing,
    the colour tables) only to reach pyplot. Its ``pyplot`` is the pyplot stand-in; any other
    name imports the real package."""

    def __getattr__(self, name: str):
        if name.startswith("__") and name.endswith("__"):
            raise AttributeError(name)
        if sys.modules.get(PACKAGE) is self:
            del sys.modules[PACKAGE]
        return getattr(importlib.import_module(PACKAGE), name)


@contextlib.contextmanager
def matplotlib_deferred() -> Iterator[None]:
    """Within: ``import matplotlib.pyplot`` costs nothing (:func:`defer_pyplot`, which stays),
    and neither does the ``matplotlib`` package it comes with when it is not imported yet (a
    stand-in, taken away again at the end, so that later imports get the real package). For
    importing toppra, whose modules import pyplot for debugging plots armplan never asks for."""
    defer_pyplot()
    pkg = None
    if PACKAGE not in sys.modules and isinstance(sys.modules.get(NAME), _DeferredPyplot):
        pkg = _DeferredPackage(PACKAGE, "stand-in for matplotlib while toppra is imported")
        pkg.__spec__ = None
        pkg.pyplot = sys.modules[NAME]
        sys.modules[PACKAGE] = pkg
    try:
        yield
    finally:
        if pkg is not None and sys.modules.get(PACKAGE) is pkg:
            del sys.modules[PACKAGE]
