"""Griffe extension: the docstrings' Sphinx markup, read as Markdown in the API reference.

The package's docstrings are numpydoc, with Sphinx roles such as ``:class:`~ocp.plan.result.Result```
or ``:meth:`Session.run```. mkdocstrings renders Markdown, where those roles would show as they are
written. This extension rewrites each role, once the package is loaded, into an *optional*
autorefs reference: a link when the object has a page in the reference, plain code otherwise (so a
role naming an undocumented module is no broken link). A leading ``~`` keeps the last name only, as
in Sphinx. Relative names (``Session.run``) are looked up from the object outwards, then the module;
the lazily exported names of ``ocp`` (``ocp.solve``) point at the modules that define them. A
paragraph ending in reST's ``::`` (an indented literal block follows, which Markdown also reads as
code) ends in ``:``.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import griffe

LITERAL = re.compile(r"(?<=\S)::$", re.MULTILINE)
ROLE = re.compile(r":(?:py:)?(?:mod|class|func|meth|attr|data|exc|obj|const|term):`(~?)([^`<>]+?)`")
_PUBLIC = Path(__file__).resolve().parents[2] / "ocp" / "__init__.py"


def _lazy_exports() -> dict[str, str]:
    """``ocp``'s lazily exported names -> their home modules (the ``_EXPORTS`` table of ``ocp/__init__.py``)."""
    tree = ast.parse(_PUBLIC.read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "_EXPORTS" for t in node.targets):
            return ast.literal_eval(node.value)
    return {}


class SphinxRoles(griffe.Extension):
    """Rewrite Sphinx roles in every docstring of the loaded packages."""

    def __init__(self) -> None:
        super().__init__()
        self.exports = _lazy_exports()

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader, **kwargs) -> None:
        self.collection = loader.modules_collection
        self._walk(pkg)

    def _walk(self, obj: griffe.Object) -> None:
        if obj.docstring is not None:
            text = ROLE.sub(lambda m: self._reference(m, obj), obj.docstring.value)
            obj.docstring.value = LITERAL.sub(":", text)
        for member in obj.members.values():
            if not member.is_alias:
                self._walk(member)

    def _resolve(self, name: str, obj: griffe.Object) -> str:
        head, _, rest = name.partition(".")
        if head == "ocp" and rest.split(".")[0] in self.exports:
            return f"{self.exports[rest.split('.')[0]]}.{rest}"
        if head in ("ocp", "baselines"):
            return name
        scope: griffe.Object | None = obj
        while scope is not None:
            candidate = f"{scope.path}.{name}"
            if self._exists(candidate):
                return candidate
            scope = scope.parent
        return name

    def _exists(self, path: str) -> bool:
        try:
            self.collection[path]
        except (KeyError, ValueError, griffe.AliasResolutionError, griffe.CyclicAliasError):
            return False
        return True

    def _reference(self, match: re.Match, obj: griffe.Object) -> str:
        short, name = match.group(1), match.group(2).strip()
        title = name.rsplit(".", 1)[-1] if short else name
        return f'<autoref identifier="{self._resolve(name, obj)}" optional><code>{title}</code></autoref>'
