"""The package's one seam to plugins: entry points of installed distributions, loaded by group.

A plugin is a distribution that declares entry points in these groups (``pyproject.toml``,
``[project.entry-points."GROUP"]``); the thesis's methods are one, declared by this project's own
``pyproject.toml``:

``reorient.methods``
    ``PLUGIN = "module:object"``: a :class:`ocp.methods.Method`, or a tuple of them (registered in
    that order, which is the order of ``reorient compare``'s table).
``reorient.warmstarts``
    ``PLUGIN = "module:object"``: a warm-start :class:`ocp.warmstart.registry.Family`, or a tuple.
``reorient.commands``
    ``PLUGIN = "module:add_parsers"``, called with the ``reorient`` subparsers to add commands.
``reorient.studies``
    ``PLUGIN = "module:add_parsers"``, called with the ``reorient study`` subparsers to add studies.

An entry point's name is its plugin's (``PLUGIN``), for the messages; the methods and families
carry their own names.

The registries ask :func:`load` for their group the first time they are used, so a plugin's
module is imported only when its group is needed. A plugin that fails to import, or names
something of the wrong kind, is a :class:`~ocp.errors.PluginError`: one line naming the entry
point and its module, never a traceback from someone else's import.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ocp.errors import PluginError

if TYPE_CHECKING:
    from importlib.metadata import EntryPoint

__all__ = ["GROUPS", "entry_points", "load"]

GROUPS = ("reorient.methods", "reorient.warmstarts", "reorient.commands", "reorient.studies")


def entry_points(group: str) -> list[EntryPoint]:
    """The installed distributions' entry points of ``group``."""
    from importlib.metadata import entry_points as installed  # local: about 40 ms, paid when a registry is used

    return list(installed(group=group))


def _entries(group: str) -> list[EntryPoint]:
    if group not in GROUPS:
        raise ValueError(f"unknown plugin group {group!r}; the groups are {', '.join(GROUPS)}")
    return entry_points(group)


def load(group: str, kind: type | None = None) -> list[tuple[str, object]]:
    """Every entry point of ``group``, loaded: ``(name, object)`` pairs in discovery order.

    Parameters
    ----------
    group : str
        One of :data:`GROUPS`.
    kind : type, optional
        What each object must be: a ``kind`` or a tuple or list of them, returned one pair each
        (else any object, e.g. a function, returned as it is).

    Raises
    ------
    PluginError
        An entry point whose module fails to import or lacks the object, or whose object is not a
        ``kind``; the message names the group, the entry point and its value.
    """
    loaded = []
    for entry in _entries(group):
        where = f"{group} plugin {entry.name!r} ({entry.value})"
        try:
            obj = entry.load()
        except Exception as exc:  # any failure inside another distribution's import: reported in one line
            raise PluginError(f"{where} failed to load: {type(exc).__name__}: {exc}".splitlines()[0]) from None
        if kind is None:
            loaded.append((entry.name, obj))
            continue
        objs = list(obj) if isinstance(obj, (tuple, list)) else [obj]
        wrong = [type(o).__name__ for o in objs if not isinstance(o, kind)]
        if wrong or not objs:
            raise PluginError(f"{where} gives {'a ' + wrong[0] if wrong else 'nothing'}, "
                              f"not a {kind.__name__} or a tuple of them")
        loaded += [(entry.name, o) for o in objs]
    return loaded
