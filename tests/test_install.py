"""The install: one extra per optional capability, a one-line error naming it when it is missing, a
core that imports without any of them, ``reorient --version``, and default outputs outside the
tracked tree (``out/``, never ``results/``)."""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

from ocp.cli import build_parser, main
from ocp.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
PLANAR3_URDF = ROOT / "ocp" / "model" / "robots" / "urdf" / "planar3.urdf"

# extra -> the modules it provides (a missing one is simulated by a None in sys.modules)
EXTRAS = {"urdf": ("yourdfpy", "trimesh"), "mujoco": ("mujoco",), "video": ("imageio_ffmpeg",),
          "dask": ("dask", "distributed"), "peers": ("rockit",)}
TEST_ONLY = ("pinocchio", "selenium", "yaml")


def hides(monkeypatch, *modules: str) -> None:
    """Make ``import MODULE`` fail as it does when the distribution is not installed."""
    for name in modules:
        monkeypatch.setitem(sys.modules, name, None)


def assert_names_extra(message: str, extra: str) -> None:
    assert "\n" not in message.strip() and "Traceback" not in message, message
    assert f"pip install 'reorient[{extra}]'" in message, message


def test_the_extras_are_declared_one_per_capability():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    extras = project["optional-dependencies"]
    # corpus: the public URDFs of a study (bench --corpus), docs: the site; neither is needed by the suite
    assert set(extras) == {*EXTRAS, "corpus", "docs", "test"}
    # what the demo needs, and no more (the solve's loop search takes scipy; figures, matplotlib and pillow)
    base = {re.split(r"[<>=\[ ]", r)[0] for r in project["dependencies"]}
    assert base == {"casadi", "numpy", "scipy", "matplotlib", "pillow", "threadpoolctl"}
    # make test installs the test extra: every capability the suite exercises (all but corpus and docs)
    assert f"reorient[{','.join(EXTRAS)}]" in extras["test"]


def test_every_module_imports_without_the_extras():
    """The demo's install has none of them: no module may import one at its top level."""
    blocked = [m for mods in EXTRAS.values() for m in mods] + list(TEST_ONLY)
    code = (f"import sys\nfor m in {blocked!r}: sys.modules[m] = None\n"
            "import pkgutil, importlib, ocp, baselines\n"
            "names = [m.name for pkg in (ocp, baselines) for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.')]\n"
            "for name in names:\n"
            "    if not name.endswith('__main__'): importlib.import_module(name)\n"
            "print(len(names))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert int(proc.stdout) > 50


def test_urdf_without_its_extra(monkeypatch, tmp_path, capsys):
    hides(monkeypatch, *EXTRAS["urdf"])
    from ocp.model.robot import load_robot
    with pytest.raises(InputError) as exc:
        load_robot(str(PLANAR3_URDF))
    assert_names_extra(str(exc.value), "urdf")
    out = tmp_path / "planar3.toml"
    assert main(["robot", "import", str(PLANAR3_URDF), "--out", str(out)]) == 2
    assert_names_extra(capsys.readouterr().err, "urdf")
    assert not out.exists()


def test_mujoco_plant_without_its_extra(monkeypatch, tmp_path, capsys):
    hides(monkeypatch, *EXTRAS["mujoco"])
    from ocp.model.mjcf import MujocoPlant, mujoco_model
    from ocp.model.robot import load_robot
    robot = load_robot("planar3")
    for make in (mujoco_model, MujocoPlant):
        with pytest.raises(InputError) as exc:
            make(robot)
        assert_names_extra(str(exc.value), "mujoco")
    out = tmp_path / "track"
    assert main(["track", str(ROOT / "results" / "planar3-flip" / "ocp"), "--plant", "mujoco", "--out", str(out)]) == 2
    assert_names_extra(capsys.readouterr().err, "mujoco")
    assert not out.exists()


def test_dask_scheduler_without_its_extra(monkeypatch):
    hides(monkeypatch, *EXTRAS["dask"])
    from ocp.solver.executor import run_tasks
    with pytest.raises(InputError) as exc:
        run_tasks(abs, [1, -2], scheduler="tcp://127.0.0.1:8786")
    assert_names_extra(str(exc.value), "dask")
    assert "scheduler" in str(exc.value)


def test_peers_without_their_extra(monkeypatch):
    hides(monkeypatch, *EXTRAS["peers"])
    from ocp.tools.peers import require_rockit
    with pytest.raises(InputError) as exc:
        require_rockit()
    assert_names_extra(str(exc.value), "peers")


def test_mp4_without_its_extra_names_it_and_writes_a_gif(monkeypatch, tmp_path):
    """No ffmpeg (neither the video extra's nor one on PATH): a GIF, and a one-line note naming the extra."""
    from vizdata import write_plan

    from ocp.plan.plan import Plan
    from ocp.viz import animation
    hides(monkeypatch, *EXTRAS["video"])
    monkeypatch.setattr(animation.shutil, "which", lambda name: None)
    assert animation.find_ffmpeg() is None
    plan = Plan.read(write_plan(tmp_path / "plan", "planar3", 0.5))
    settings = animation.AnimationSettings(fps=4.0, view="top", width_px=64, height_px=64)
    report = animation.animate_plan(plan, tmp_path / "a.mp4", "mp4", settings)
    assert report.format == "gif" and report.path.is_file()
    assert_names_extra(report.note, "video")


def test_screenshot_without_chromium_says_how_to_get_it(monkeypatch, tmp_path):
    """A browser is a system package, not an extra: the one line says how to install it."""
    from ocp.viz.browser import screenshot
    monkeypatch.setenv("REORIENT_CHROMIUM", str(tmp_path / "no-such-chromium"))
    with pytest.raises(InputError) as exc:
        screenshot(tmp_path / "page.html", tmp_path / "page.png")
    message = str(exc.value)
    assert "\n" not in message and "apt-get install chromium" in message


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code in (0, None)
    assert capsys.readouterr().out == f"reorient {metadata.version('reorient')}\n"
    proc = subprocess.run([sys.executable, "-m", "ocp.cli", "--version"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == f"reorient {metadata.version('reorient')}"


def _options(parser: argparse.ArgumentParser, path: str = "reorient"):
    """Every option of every (sub)command: (command path, action)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _options(sub, f"{path} {name}")
        else:
            yield path, action


def test_no_default_output_is_under_results():
    """Commands write to --out, else under out/ (git-ignored); results/ only when asked (--out results/...)."""
    checked = 0
    for command, action in _options(build_parser()):
        if not any(s.startswith("--out") for s in action.option_strings):
            continue
        checked += 1
        default = action.default
        assert default is None or Path(default).parts[0] == "out", (command, action.option_strings, default)
        assert "default results" not in (action.help or ""), (command, action.help)
    assert checked > 10


@pytest.mark.parametrize("args, runner, expected", [
    ([], "ocp.tools.bench.run_bench", "out/bench.md"),
    (["--peers"], "ocp.tools.peers.run_peers", "out/peers.md"),
    (["--out", "results/bench.md"], "ocp.tools.bench.run_bench", "results/bench.md"),
])
def test_bench_writes_under_out_by_default(args, runner, expected, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    seen = {}

    def fake(scenarios, repeat, *rest, **kwargs):
        seen["out"] = next(a for a in (*rest, *kwargs.values()) if isinstance(a, Path))
        return 0

    monkeypatch.setattr(runner, fake)
    assert main(["bench", *args]) == 0
    assert seen["out"] == Path(expected)


@pytest.mark.parametrize("mode, writer", [("--optimality", "ocp.tools.optimality.run_optimality"),
                                          ("--scaling", "ocp.tools.scaling.write_scaling")])
def test_bench_studies_write_under_out_by_default(mode, writer, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)

    class Written(Exception):
        pass

    def fake(*args, **kwargs):
        raise Written([a for a in (*args, *kwargs.values()) if isinstance(a, Path)])

    monkeypatch.setattr("ocp.tools.scaling.run_scaling", lambda config, progress=None: None)
    monkeypatch.setattr(writer, fake)
    with pytest.raises(Written) as exc:
        main(["bench", mode])
    assert exc.value.args[0] == [Path("out")]


def test_cm_errors_are_an_explicit_extra():
    """--perturb 5% means mass and inertia errors; CM errors only with --cm-error (the README's tables)."""
    from ocp.cli.common import track_settings
    from ocp.execute.track import TrackSettings
    assert TrackSettings(plant="perturbed").cm_error == 0.0
    parser = build_parser()
    for argv in (["study", "robustness"], ["track", "PLAN", "--out", "x", "--plant", "perturbed"]):
        args = parser.parse_args(argv)
        settings = track_settings(args, "perturbed")
        assert (settings.perturb, settings.cm_error) == (0.05, 0.0), argv
    args = parser.parse_args(["study", "robustness", "--cm-error", "5%"])
    assert track_settings(args, "perturbed").cm_error == 0.05
