"""The documentation's examples work: README.md and docs/*.md, read as a user reads them.

* every command line of a ```sh block that starts with ``reorient`` parses with the real parser
  (lines ending in ``\\`` continue; ``#`` starts a comment; the placeholders of :data:`PLACEHOLDERS`
  stand for sample values);
* every ``<!-- reorient-help: CMD -->`` marker (the site prints ``reorient CMD --help`` there) names
  a command;
* the ```python blocks of each page run, in order and in one namespace, in a fresh directory with
  ``MPLBACKEND=Agg`` (a failure points at the page's line);
* every ```toml block is TOML, and one with a ``title="NAME.toml"`` is a whole file, checked by the
  robot, scenario or URDF overrides reader;
* the first plan's output quoted by the README and the getting-started page is what the command
  prints now (times and the derivative cache's state masked);
* the README stays short.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").rglob("*.md"))]
README_MAX_LINES = 250

PLACEHOLDERS = {"SCENARIO": "planar3-flip", "DIR": "out/planar3-flip", "PLAN_DIR": "out/planar3-flip",
                "FILE.urdf": "robot.urdf", "FILE.csv": "trajectory.csv", "FILE": "out/file"}
FENCE = re.compile(r"^(?P<indent>[ ]*)```(?P<info>[^\n`]*)\n(?P<body>.*?)^(?P=indent)```[ ]*$", re.M | re.S)
HELP_MARKER = re.compile(r"^<!-- reorient-help: ([a-z0-9 -]+?) -->$", re.M)
DEMO_COMMAND = "reorient solve planar3-flip --export ros --export npz --out /tmp/demo"


def _blocks(page: Path, language: str) -> list[tuple[int, dict[str, str], str]]:
    """The fenced blocks of ``language`` on ``page``: (line of the first code line, attributes, code)."""
    text = page.read_text()
    found = []
    for match in FENCE.finditer(text):
        words = match["info"].strip().split(None, 1)
        if not words or words[0] != language:
            continue
        attrs = dict(re.findall(r'(\w+)="([^"]*)"', words[1] if len(words) > 1 else ""))
        indent = len(match["indent"])
        code = "\n".join(line[indent:] for line in match["body"].splitlines())
        found.append((text.count("\n", 0, match.start("body")) + 1, attrs, code))
    return found


def _command_lines(code: str) -> list[str]:
    joined = code.replace("\\\n", " ")
    return [line.strip() for line in joined.splitlines() if line.strip().startswith("reorient ")]


def _examples(language: str) -> list:
    return [pytest.param(page, line, attrs, code, id=f"{page.relative_to(ROOT)}:{line}")
            for page in PAGES for line, attrs, code in _blocks(page, language)]


@pytest.fixture(scope="module")
def parser() -> argparse.ArgumentParser:
    from ocp.cli import build_parser

    return build_parser()


@pytest.mark.parametrize("page, line, attrs, code", _examples("sh"))
def test_every_command_shown_parses(parser, page, line, attrs, code):
    from ocp.errors import InputError

    for command in _command_lines(code):
        args = [PLACEHOLDERS.get(word, word) for word in shlex.split(command, comments=True)[1:]]
        try:
            parser.parse_args(args)
            error = None
        except InputError as exc:
            error = str(exc)
        assert error is None, f"{page.relative_to(ROOT)}:{line}: {command}\n  {error}"


def test_every_help_marker_names_a_command(parser):
    markers = [(page, m.group(1)) for page in PAGES for m in HELP_MARKER.finditer(page.read_text())]
    assert markers, "the commands page prints every command's --help"
    for page, command in markers:
        current = parser
        for word in command.split():
            subparsers = [a for a in current._actions if isinstance(a, argparse._SubParsersAction)]
            assert subparsers and word in subparsers[0].choices, f"{page.name}: 'reorient {command}' is no command"
            current = subparsers[0].choices[word]


def test_the_command_reference_covers_every_command(parser):
    """Every top-level command has its own section on the commands page."""
    text = (ROOT / "docs" / "commands.md").read_text()
    commands = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)][0].choices
    missing = [name for name in commands if not re.search(rf"^### {name}\b", text, re.M)]
    assert not missing, f"docs/commands.md has no section for: {', '.join(missing)}"


_RUNNER = """
import json, sys
namespace = {"__name__": "__main__"}
for page, line, code in json.load(sys.stdin):
    exec(compile("\\n" * (line - 1) + code, page, "exec"), namespace)
"""


@pytest.mark.parametrize("page", [p for p in PAGES if _blocks(p, "python")], ids=lambda p: str(p.relative_to(ROOT)))
def test_every_python_snippet_runs(page, tmp_path):
    snippets = [(str(page), line, code) for line, _, code in _blocks(page, "python")]
    env = dict(os.environ, MPLBACKEND="Agg")
    run = subprocess.run([sys.executable, "-c", _RUNNER], input=json.dumps(snippets), cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, f"a snippet of {page.relative_to(ROOT)} failed:\n{run.stderr[-3000:]}"


@pytest.mark.parametrize("page, line, attrs, code", _examples("toml"))
def test_every_toml_block_is_valid(page, line, attrs, code, tmp_path):
    from ocp.model.robot import parse_robot
    from ocp.model.urdf import read_overrides
    from ocp.problem.scenario import parse_scenario

    data = tomllib.loads(code)
    title = attrs.get("title", "")
    if not title.endswith(".toml"):
        return  # an excerpt: TOML is all it promises
    if title.endswith(".overrides.toml"):
        (tmp_path / title).write_text(code)
        read_overrides(tmp_path / title)
    elif isinstance(data.get("link"), list):
        parse_robot(code, source=title)
    elif "target_attitude" in data or "target_quaternion" in data:
        parse_scenario(code, source=title)
    else:
        pytest.fail(f"{page.relative_to(ROOT)}:{line}: {title} is neither a robot, a scenario nor an overrides file")


def test_readme_is_short():
    lines = README.read_text().count("\n")
    assert lines <= README_MAX_LINES, f"README.md has {lines} lines; the details belong in docs/"


def _normalised(text: str, out: str) -> list[str]:
    """Output lines with the run's times, the cache's state and the output directory masked."""
    text = text.replace(out, "/tmp/demo")
    for pattern, replacement in [
            (r"compiled, loaded from the cache \(\d+\.\d+ s\)", "compiled <cache>"),
            (r"compiled now \(\d+\.\d+ s, cached for next time\)", "compiled <cache>"),
            (r"warm start \d+\.\d+ s, build \d+\.\d+ s, solve \d+\.\d+ s", "warm start <t>, build <t>, solve <t>"),
            (r"\(\d+\.\d+ s\)$", "(<t>)"),
            (r"  \d+\.\d+ s$", "  <t>"),
            (r", \d+\.\d+ s and (\d+) iterations more", r", <t> and \1 iterations more")]:
        text = re.sub(pattern, replacement, text, flags=re.M)
    return [line.rstrip() for line in text.strip().splitlines()]


def _quoted_output(page: Path) -> str:
    """The ```text block right after the ```sh block that runs :data:`DEMO_COMMAND` on ``page``."""
    text = page.read_text()
    start = text.index(DEMO_COMMAND)
    match = re.compile(r"```text\n(.*?)```", re.S).search(text, start)
    assert match, f"{page.name}: no output block after {DEMO_COMMAND!r}"
    return match.group(1)


def test_the_quoted_first_plan_is_what_solve_prints(tmp_path):
    from ocp.transcription.compiled import find_compiler

    if find_compiler() is None:
        pytest.skip("the quoted output is that of compiled derivatives")
    out = str(tmp_path / "demo")
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    args = shlex.split(DEMO_COMMAND)[1:-1] + [out]
    run = subprocess.run([sys.executable, "-m", "ocp.cli", *args], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-3000:]
    printed = _normalised(run.stdout, out)
    for page in (README, ROOT / "docs" / "getting-started.md"):
        assert _normalised(_quoted_output(page), "/tmp/demo") == printed, (
            f"{page.relative_to(ROOT)} quotes another output than `{DEMO_COMMAND}` prints now:\n" + run.stdout)
