"""Names that moved to another module: they still resolve, with a warning, for a
release (CHANGELOG)."""

from __future__ import annotations

import importlib
import warnings


def moved(module: str, targets: dict[str, str]):
    """A module ``__getattr__`` for ``module`` under which each name of ``targets``
    resolves in the module it maps to, with a DeprecationWarning."""

    def __getattr__(name):
        if name in targets:
            warnings.warn(
                f"{module}.{name} moved to {targets[name]}.{name}",
                DeprecationWarning,
                stacklevel=2,
            )
            return getattr(importlib.import_module(targets[name]), name)
        raise AttributeError(f"module {module!r} has no attribute {name!r}")

    return __getattr__
