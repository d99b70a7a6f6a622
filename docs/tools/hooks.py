"""MkDocs hooks: what the site takes from the repository at build time instead of copies in docs/.

* ``on_files``: the files of ``results/`` that the pages show or link (:data:`RESULTS`) are added to
  the site at ``results/...``, so a page links them as ``results/demo/animation.gif``; a link to a
  file of ``results/`` not listed here is a broken link, which the strict build refuses.
* ``on_page_markdown``: a line ``<!-- reorient-help: solve -->`` becomes a folded block with the
  ``--help`` of ``reorient solve``, printed by the real parser (plugins' commands included), so the
  option lists cannot go stale. A command the parser does not know fails the build.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import re
from pathlib import Path

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ("demo/animation.gif", "demo/viewer.png", "demo/view.html", "demo/joint_path.png",
           "optimality.png", "scaling.png", "planar3-flip/comparison.html")
HELP = re.compile(r"^<!-- reorient-help: ([a-z0-9 -]+?) -->$", re.MULTILINE)
WIDTH = "100"  # columns of the --help text


def on_files(files: Files, config, **kwargs) -> Files:
    for name in RESULTS:
        path = ROOT / "results" / name
        if not path.is_file():
            raise PluginError(f"docs/tools/hooks.py: results/{name} is listed in RESULTS but missing")
        files.append(File.generated(config, f"results/{name}", abs_src_path=str(path)))
    return files


def _help(command: str) -> str:
    from ocp.cli import build_parser

    parser = build_parser()
    words = command.split()
    for word in words:
        actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not actions or word not in actions[0].choices:
            raise PluginError(f"<!-- reorient-help: {command} -->: 'reorient {command}' is not a command")
        parser = actions[0].choices[word]
    out, columns = io.StringIO(), os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = WIDTH  # argparse wraps to the terminal's width
    try:
        with contextlib.redirect_stdout(out):
            parser.print_help()
    finally:
        if columns is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = columns
    return out.getvalue().rstrip()


def on_page_markdown(markdown: str, page, config, files, **kwargs) -> str:
    def block(match: re.Match) -> str:
        command = match.group(1)
        text = "\n".join(f"        {line}".rstrip() for line in _help(command).splitlines())
        return f'??? example "`reorient {command} --help`"\n\n    ```text\n{text}\n    ```\n'

    return HELP.sub(block, markdown)
