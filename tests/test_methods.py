"""The method registry (``ocp.methods``) and the plugin seam (``ocp.plugins``): the planner and the
thesis's methods by name, compare asking the registry, broken plugins as one line, and a planner
package that never names the package of the methods that plug into it."""

import csv
import re
import tokenize
from importlib.metadata import EntryPoint
from pathlib import Path

import pytest

from ocp import methods, plugins
from ocp.cli import main
from ocp.errors import InputError, PluginError, ReorientError
from ocp.methods import Method, MethodSettings
from ocp.warmstart import Family, family, family_names, multistart_family

ROOT = Path(__file__).resolve().parents[1]


def test_registry_lists_the_planner_then_the_thesis_methods():
    assert methods.method_names() == ["ocp", "sinusoid", "gradient", "gradient-search", "adaptive"]
    assert methods.method("ocp") is methods.PLANNER and methods.PLANNER.verified
    for m in methods.methods():
        assert m.description and "\n" not in m.description
        assert m.verified == (m.name == "ocp")  # the baselines' results are verified by the caller
    with pytest.raises(InputError, match="unknown method 'magic'; choose from ocp, sinusoid"):
        methods.method("magic")


def test_settings_name_the_bad_field():
    with pytest.raises(InputError, match="rate"):
        MethodSettings(rate_hz=0.0)
    with pytest.raises(InputError, match="seed"):
        MethodSettings(seed=1.5)
    with pytest.raises(InputError, match="takes no option nodez .*it takes amplitudes"):
        MethodSettings(options={"nodez": 3}).options_for("sinusoid", ("amplitudes",))
    assert MethodSettings(tolerance_deg=0.5).verify_settings().tolerance_deg == 0.5


def _stored_plan(problem, settings, progress=None):
    """A fake method: the planner's committed planar3-flip plan, read back (unverified)."""
    from ocp.plan.io import read_trajectory
    from ocp.plan.result import Result

    traj = read_trajectory(ROOT / "results" / "planar3-flip" / "ocp" / "trajectory.csv", n_joints=2)
    if progress is not None:
        progress(f"stored plan, seed {settings.seed}")
    return Result(method="stored", robot=problem.robot, trajectory=traj, initial_quaternion=problem.initial_quaternion,
                  target_quaternion=problem.target_quaternion, converged=True, status="file", message="read back",
                  limits=problem.limits)


@pytest.fixture
def stored_method():
    fake = methods.register(Method("stored", "the committed planar3-flip plan, read back", _stored_plan))
    yield fake
    methods.unregister("stored")


def test_compare_runs_a_registered_method(stored_method, tmp_path, capsys):
    assert "stored" in methods.method_names()
    with pytest.raises(PluginError, match="two methods are called 'stored'"):
        methods.register(stored_method)
    out = tmp_path / "cmp"
    assert main(["compare", "planar3-flip", "--methods", "stored", "--seed", "7", "--out", str(out)]) == 0
    rows = list(csv.DictReader((out / "comparison.csv").open()))
    assert [r["method"] for r in rows] == ["stored"] and rows[0]["success"] == "True"  # verified by compare
    assert float(rows[0]["duration s"]) == pytest.approx(3.0, abs=0.01)
    assert "stored plan, seed 7" in capsys.readouterr().err  # the settings and progress reach the method


@pytest.fixture
def fresh_registries(monkeypatch):
    """Registries that load their plugins again (from the entry points a test fakes)."""
    import ocp.warmstart.registry as warmstarts

    monkeypatch.setattr(methods, "_METHODS", {"ocp": methods.PLANNER})
    monkeypatch.setattr(methods, "_loaded", False)
    warmstarts.family_names()  # loaded first: the built-in modules register their families once, when imported
    builtin = {name: fam for name, fam in warmstarts._FAMILIES.items() if fam.build.__module__.startswith("ocp.")}
    monkeypatch.setattr(warmstarts, "_FAMILIES", builtin)
    monkeypatch.setattr(warmstarts, "_loaded", False)

    def fake(entries):
        def entry_points(group):
            return [EntryPoint(name, value, group) for g, name, value in entries if g == group]
        monkeypatch.setattr(plugins, "entry_points", entry_points)
    return fake


def test_a_broken_plugin_is_one_line_naming_it(fresh_registries, tmp_path, capsys):
    fresh_registries([("reorient.methods", "broken", "nosuch_plugin_module:METHODS")])
    with pytest.raises(PluginError, match=r"reorient.methods plugin 'broken' \(nosuch_plugin_module:METHODS\) "
                                          "failed to load: ModuleNotFoundError"):
        methods.method_names()
    assert main(["compare", "planar3-flip", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "'broken'" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_a_plugin_of_the_wrong_kind_is_refused(fresh_registries):
    fresh_registries([("reorient.methods", "odd", "ocp.methods:GROUP")])
    with pytest.raises(PluginError, match="'odd' .* gives a str, not a Method or a tuple of them"):
        methods.method("ocp")


def test_without_plugins_the_planner_is_alone(fresh_registries):
    fresh_registries([])
    assert methods.method_names() == ["ocp"]
    assert family_names() == ["file", "gait", "loops"]
    assert multistart_family(2)[0].name == "gait" and multistart_family(3) is None  # start 3 is loops
    with pytest.raises(InputError, match="unknown warm start 'sinusoid'; choose auto, file, gait, loops"):
        family("sinusoid")


def test_the_thesis_methods_bring_their_warm_starts():
    assert set(family_names()) == {"loops", "gait", "file", "sinusoid", "gradient", "adaptive"}
    for m in methods.methods():
        assert m.warm_start is None or m.warm_start in family_names()
    # auto's fallbacks by rank, and the multi-start starts each family makes
    ranked = sorted((f.fallback, f.name) for f in map(family, family_names()) if f.fallback is not None)
    assert ranked == [(0, "loops"), (1, "sinusoid"), (2, "gait")]
    claims = {k: (multistart_family(k)[0].name, multistart_family(k)[1]) for k in range(12) if multistart_family(k)}
    assert claims == {2: ("gait", 0), 3: ("sinusoid", 1), 4: ("sinusoid", 1), 5: ("sinusoid", 0),
                      6: ("sinusoid", 0), 7: ("sinusoid", 2), 8: ("sinusoid", 2)}


def add_a_second_compare(sub):
    sub.add_parser("compare")


def test_a_plugin_command_cannot_take_a_name(fresh_registries, tmp_path, capsys):
    fresh_registries([("reorient.commands", "dup", "test_methods:add_a_second_compare")])
    assert main(["compare", "planar3-flip", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "reorient.commands plugin 'dup'" in err and "conflicting" in err


def test_the_thesis_commands_come_from_the_plugin(fresh_registries, capsys):
    fresh_registries([])
    for argv in (["baseline", "sinusoid", "--out", "x"], ["study", "delay"]):
        assert main(argv) == 2
        assert "invalid choice" in capsys.readouterr().err


def _no_guess(request):
    raise ReorientError("nothing")


CLAIMS_THE_GAIT_START = Family("claimer", _no_guess, "a test family that claims start 2", multistart_variants={2: 0})


def test_two_families_cannot_make_the_same_start(fresh_registries):
    fresh_registries([("reorient.warmstarts", "claimer", "test_methods:CLAIMS_THE_GAIT_START")])
    with pytest.raises(PluginError, match="plugin 'claimer': the claimer family claims multi-start start 2, "
                                          "which the gait family makes"):
        family_names()


MODULE_PATH = re.compile(r"\bbaselines(\.[A-Za-z_]|/|:)|[\"']baselines[\"']")


def _names_of_the_plugin_package(path: Path) -> list[str]:
    """Where a source file names ``baselines``: as code (an import, an attribute), or in a string or
    comment as a module path (``baselines.x``, ``baselines/``) or a name (``"baselines"``).
    The word in prose ("for the baselines.") is not a name."""
    hits = []
    with path.open("rb") as fh:
        for tok in tokenize.tokenize(fh.readline):
            if (tok.type == tokenize.NAME and tok.string == "baselines"
                    or tok.type in (tokenize.STRING, tokenize.COMMENT) and MODULE_PATH.search(tok.string)):
                hits.append(f"{path.name}:{tok.start[0]}: {tok.string.strip()[:80]}")
    return hits


def test_the_planner_package_never_names_the_baselines():
    hits = [f"{path.parent.name}/{hit}" for path in sorted((ROOT / "ocp").rglob("*.py"))
            for hit in _names_of_the_plugin_package(path)]
    assert hits == []


@pytest.mark.parametrize("text, named", [
    ("from baselines.sinusoid import plan_sinusoid\n", True),
    ("import importlib\nimportlib.import_module('baselines')\n", True),
    ('PROVIDERS = ("ocp.warmstart.loops", "baselines.warmstart")\n', True),
    ("# see baselines/gradient.py\n", True),
    ('"""The thesis\'s eta vectors, for reports and baselines."""\n', False),
])
def test_the_scan_finds_what_it_must(text, named, tmp_path):
    path = tmp_path / "probe.py"
    path.write_text(text)
    assert bool(_names_of_the_plugin_package(path)) == named
