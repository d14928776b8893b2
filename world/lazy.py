"""Lazy public names for a package's `__init__` (PEP 562): `import world` stays as light as
an empty package (not even `typing`), and `world.generate_scene` imports `world.generate` on
first use."""

from __future__ import annotations

import importlib


def lazy_exports(package: str, exports: dict[str, str]) -> tuple:
    """`(__getattr__, __dir__)` for `package`, whose public `name` lives in its module
    `exports[name]`."""

    def __getattr__(name: str) -> object:
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{exports[name]}"), name)
        vars(importlib.import_module(package))[name] = value  # looked up once
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(importlib.import_module(package))) | set(exports))

    return __getattr__, __dir__
