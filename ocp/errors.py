"""Exception types. Anything a user can fix raises :class:`InputError` (CLI exit code 2)."""

from __future__ import annotations


class ReorientError(Exception):
    """Base class of every error this package raises on purpose."""


class InputError(ReorientError, ValueError):
    """Bad user input: a malformed file, a non-physical parameter, an impossible request.

    Parameters
    ----------
    message : str
        One line that says what is wrong and how to fix it.
    source : str, optional
        The file (or other origin) the bad value came from.
    field : str, optional
        The dotted name of the offending field, e.g. ``link[2].mass``.
    """

    def __init__(self, message: str, source: str | None = None, field: str | None = None):
        self.source = source
        self.field = field
        self.detail = message
        prefix = ": ".join(part for part in (source, field) if part)
        super().__init__(f"{prefix}: {message}" if prefix else message)


class RobotFileError(InputError):
    """A robot description that cannot describe a physical serial chain."""


class PluginError(InputError):
    """An installed plugin (an entry point of :mod:`ocp.plugins`' groups) that cannot be used.

    Its message names the entry point and its module: reinstall or remove that distribution.
    """
