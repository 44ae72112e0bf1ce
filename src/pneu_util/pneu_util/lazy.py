"""Re-exports that are imported on first use (PEP 562), for package ``__init__`` modules.

A console entry point imports its package's ``__init__`` before anything else; if that
``__init__`` imported the package's cores, a Ctrl-C during start-up would land in those imports
before :mod:`pneu_util.early` has its handlers. With :func:`lazy_exports` the ``__init__``
imports nothing and still offers ``from package import Name``. Standard library only.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ['lazy_exports']


def lazy_exports(package: str, exports: Mapping[str, str]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for ``package`` re-exporting ``exports``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    exports : Mapping[str, str]
        Public name -> the module that defines it, absolute or relative to ``package``
        (``'.control.config'``).

    Examples
    --------
    In ``mypkg/__init__.py``::

        __getattr__, __dir__ = lazy_exports(__name__, {'Thing': '.things'})
    """

    def __getattr__(name: str) -> Any:
        module = exports.get(name)
        if module is None:
            msg = f'module {package!r} has no attribute {name!r}'
            raise AttributeError(msg)
        return getattr(importlib.import_module(module, package), name)

    def __dir__() -> list[str]:
        return sorted(exports)

    return __getattr__, __dir__
