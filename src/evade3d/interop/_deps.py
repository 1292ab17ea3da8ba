"""Optional packages: import on demand, or fail with one line naming the extra to install."""

from __future__ import annotations

import importlib
from types import ModuleType

from evade3d.errors import Evade3dError


class MissingExtraError(Evade3dError):
    """An optional package is not installed; the message names the extra that brings it."""


def require(module: str, extra: str, purpose: str) -> ModuleType:
    """Import ``module`` or raise MissingExtraError telling which extra installs it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(
            f"{purpose} needs the Python package {module.split('.')[0]!r}: "
            f"pip install 'evade3d[{extra}]'"
        ) from exc
