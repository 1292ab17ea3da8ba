"""Typed errors; each subclasses ValueError and names what is wrong."""

from __future__ import annotations


class Evade3dError(ValueError):
    """Base of every error evade3d raises on bad input."""


class ScenarioError(Evade3dError):
    """A scenario file is unreadable or invalid: names the file, the key path and the value."""

    def __init__(self, path: str, key: str, message: str) -> None:
        self.path = path
        self.key = key
        self.message = message
        where = f"{path}: {key}" if key else path
        super().__init__(f"{where}: {message}")


class InputError(Evade3dError):
    """Bad input given to the controller or simulator at run time (shape, dtype, time, state)."""
