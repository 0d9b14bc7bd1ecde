"""Lazy package exports: a package's ``__getattr__`` that imports each public name's module on first use."""

import importlib


def lazy_exports(package, exports, *, submodules=()):
    """A package's ``__getattr__``: ``exports`` (name -> module) imported on first use (PEP 562)."""

    def __getattr__(name):
        if name in submodules:
            return importlib.import_module(f".{name}", package)
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f".{module}", package), name)

    return __getattr__
