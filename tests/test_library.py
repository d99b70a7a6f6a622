"""Plan libraries (``ocp.tools.library``, ``reorient family``, ``solve --library``): a family built on a small
planar3 grid answers an attitude between its grid points with a verified plan whose duration lies with its
neighbours'; a family gives the same plans on one process, two processes and a Dask cluster; the attitudes
of grid:N, random:N and CSV files; bad input is a one-line error (exit code 2)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ocp.cli import main
from ocp.errors import InputError
from ocp.model.rotations import attitude_error_deg, quat_from_euler_xyz
from ocp.plan.plan import Plan
from ocp.problem.scenario import load_scenario
from ocp.solver.resolve import moved_attitudes
from ocp.solver.settings import SolverSettings
from ocp.tools.library import (INDEX_FILE, MANIFEST_FILE, WARM_FILE, Library, build_family, choose_anchors,
                               continued_turn, nearest_member, parse_attitudes, path_rotation)

SPAN_DEG = 10.0   # grid:3 is -10, 0 and +10 deg about z


@pytest.fixture(scope="module")
def problem():
    return load_scenario("planar3-flip")


@pytest.fixture(scope="module")
def library(problem, tmp_path_factory):
    out = tmp_path_factory.mktemp("library") / "lib"
    build_family(problem, SolverSettings(), parse_attitudes("grid:3", problem, SPAN_DEG), out, jobs=1)
    return out


def _z(deg: float) -> np.ndarray:
    return quat_from_euler_xyz(np.radians([0.0, 0.0, deg]))


# --------------------------------------------------------------------------------------------
# the attitudes
# --------------------------------------------------------------------------------------------

def test_grid_of_a_planar_robot_is_about_its_joint_axis(problem):
    att = parse_attitudes("grid:5", problem, 20.0)
    assert np.allclose(np.degrees(att.offset), [[0, 0, -20], [0, 0, -10], [0, 0, 0], [0, 0, 10], [0, 0, 20]])
    assert np.allclose(attitude_error_deg(att.quaternion, problem.initial_quaternion), [20, 10, 0, 10, 20])
    assert np.allclose(parse_attitudes("grid:1", problem).quaternion, [problem.initial_quaternion])


def test_grid_of_a_spatial_robot_is_roll_by_pitch():
    spatial = load_scenario("spatial4-flip")
    att = parse_attitudes("grid:3", spatial, 30.0)
    assert len(att) == 9 and np.allclose(att.offset[:, 2], 0.0)
    assert sorted({round(v, 9) for v in np.degrees(att.offset[:, 0])}) == [-30.0, 0.0, 30.0]


def test_random_attitudes_are_seeded_and_within_the_span(problem):
    a, b = parse_attitudes("random:6", problem, 15.0, seed=3), parse_attitudes("random:6", problem, 15.0, seed=3)
    assert np.array_equal(a.quaternion, b.quaternion)
    assert np.all(np.abs(np.degrees(a.offset[:, 2])) <= 15.0) and np.allclose(a.offset[:, :2], 0.0)


def test_attitudes_from_csv_euler_or_quaternions(problem, tmp_path):
    euler = tmp_path / "euler.csv"
    euler.write_text("phi,rho,psi\n0,0,5\n0,0,-5\n")
    att = parse_attitudes(str(euler), problem)
    assert np.allclose(att.quaternion, [_z(5), _z(-5)])
    quats = tmp_path / "quats.csv"
    quats.write_text("1,0,0,0\n0,0,0,2\n")
    assert np.allclose(parse_attitudes(str(quats), problem).quaternion, [[1, 0, 0, 0], [0, 0, 0, 1]])


@pytest.mark.parametrize("spec, match", [("grid:0", "grid:0: N must be an integer >= 1"),
                                         ("random:x", "N must be an integer >= 1"),
                                         ("sphere:4", "must be grid:N, random:N or a FILE.csv")])
def test_bad_attitude_specs(problem, spec, match):
    with pytest.raises(InputError, match=match):
        parse_attitudes(spec, problem)


@pytest.mark.parametrize("text, match", [("0,0,5\n0,0\n", "line 2: '0,0' is not 3 finite numbers"),
                                         ("0,0,5\n0,zero,1\n", "line 2"),
                                         ("1,2\n", "line 1 has 2 values"),
                                         ("phi,rho,psi\n", "has no attitudes"),
                                         ("0,0,0,0\n", "a zero quaternion")])
def test_malformed_csv_is_one_line_naming_the_line(problem, tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=match) as info:
        parse_attitudes(str(path), problem)
    assert "\n" not in str(info.value) and "bad.csv" in str(info.value)


def test_anchors_by_farthest_point_sampling(problem):
    att = parse_attitudes("grid:7", problem, 30.0)
    assert choose_anchors(att.quaternion, problem.initial_quaternion) == [3, 0, 6]
    assert choose_anchors(att.quaternion, problem.initial_quaternion, 1) == [3]
    with pytest.raises(InputError, match="anchors"):
        choose_anchors(att.quaternion, problem.initial_quaternion, 0)


def test_a_start_that_would_turn_the_long_way_round_is_not_taken():
    quaternions = np.array([_z(0.0), _z(-10.0)])
    rotations = np.radians([[0.0, 0.0, 180.0], [0.0, 0.0, -170.0]])
    assert continued_turn(rotations[0], _z(0.0), _z(-3.0)) == pytest.approx(np.radians(183.0))
    assert nearest_member(quaternions, rotations, [0, 1], _z(3.0)) == 0
    assert nearest_member(quaternions, rotations, [0, 1], _z(-3.0)) == 1      # 0 would turn 183 deg
    assert nearest_member(quaternions, rotations, [0], _z(-3.0)) == -1
    # a 180 deg turn about z started 20 deg further about y still turns 180 deg (not sqrt(180^2 + 20^2))
    assert np.degrees(continued_turn(np.radians([0.0, 0.0, 180.0]), _z(0.0),
                                     quat_from_euler_xyz(np.radians([0.0, 20.0, 0.0])))) == pytest.approx(180.0)
    path = np.array([_z(d) for d in np.linspace(-10.0, 180.0, 50)])
    assert np.degrees(path_rotation(path)) == pytest.approx([0.0, 0.0, 190.0])
    assert np.degrees(path_rotation(path[::-1])) == pytest.approx([0.0, 0.0, -190.0])
    wobble = np.array([quat_from_euler_xyz(np.radians([20 * np.sin(a), 0.0, d]))
                       for a, d in zip(np.linspace(0, 6 * np.pi, 200), np.linspace(0.0, 90.0, 200), strict=True)])
    assert np.linalg.norm(np.degrees(path_rotation(wobble))) == pytest.approx(90.0)   # net, not path length


def test_moved_attitude_path_starts_at_the_new_attitude_and_ends_where_it_did():
    path = np.array([_z(0), _z(90), _z(180)])
    moved = moved_attitudes(path, np.array([0.0, 0.5, 1.0]), _z(10))
    assert attitude_error_deg(moved[0], _z(10)) < 1e-9 and attitude_error_deg(moved[2], _z(180)) < 1e-9
    assert attitude_error_deg(moved[1], _z(95)) < 1e-9


# --------------------------------------------------------------------------------------------
# the library
# --------------------------------------------------------------------------------------------

def test_family_writes_verified_plan_directories_and_an_index(library, problem):
    index = np.load(library / INDEX_FILE)
    assert index["success"].all() and np.all(index["attitude_error_deg"] < 0.01)
    assert list(index["directory"]) == ["attitude-000", "attitude-001", "attitude-002"]
    # the middle one (180 deg, either way round) with the whole pipeline; +10 deg from it; -10 deg too, since
    # the middle plan continued there would turn 190 deg, the long way round
    assert list(index["parent"]) == [-1, -1, 1]
    assert np.allclose(np.degrees(index["rotation"]), [[0, 0, -170.0], [0, 0, 180.0], [0, 0, 170.0]], atol=1e-3)
    t = index["duration"]
    assert t[0] < t[1] and t[2] < t[1]                 # 170 deg to turn either way round, against 180
    assert t[0] == pytest.approx(t[2], abs=0.01)       # mirror images of each other
    manifest = json.loads((library / MANIFEST_FILE).read_text())
    assert manifest["scenario"] == "planar3-flip" and manifest["anchors"] == ["attitude-001"]
    assert (library / "family.png").stat().st_size > 1000
    for k, name in enumerate(index["directory"]):
        plan = Plan.read(library / name)
        assert plan.summary["success"] and abs(plan.duration - index["duration"][k]) < 1e-12
        assert np.allclose(plan.problem().initial_quaternion, index["quaternion"][k])
        assert np.allclose(plan.problem().target_quaternion, problem.target_quaternion)
        assert (library / name / WARM_FILE).is_file()


def test_library_answers_an_attitude_between_its_grid_points(library):
    lib = Library(library)
    result = lib.plan(_z(5.0))
    assert result.success and result.verification.attitude_error_deg < 0.01
    assert result.params["library"]["member"] in ("attitude-001", "attitude-002")
    assert result.params["library"]["member_offset_deg"] == pytest.approx(5.0)
    t_lo, t_hi = lib.index.duration[2], lib.index.duration[1]    # +10 and 0 deg
    assert t_lo - 0.01 <= result.duration <= t_hi + 0.01
    labels = [h["label"] for h in result.params["history"]]
    assert labels[0].startswith("mesh") and "library plan" in labels[0] and len(labels) == 2   # no coarse meshes


def test_solve_with_library_on_the_command_line(library, tmp_path, capsys):
    out = tmp_path / "from-library"
    assert main(["solve", "planar3-flip", "--initial-attitude", "0,0,-7", "--library", str(library),
                 "--no-plots", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"] and summary["params"]["library"]["member"] == "attitude-000"
    assert np.allclose(summary["initial_quaternion"], _z(-7.0))
    assert "SUCCESS" in capsys.readouterr().out


def test_library_refuses_another_problem(library, tmp_path, capsys):
    assert main(["solve", "planar3-flip-limited", "--library", str(library), "--no-plots",
                 "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--library" in err
    with pytest.raises(InputError, match="library.json"):
        Library(tmp_path)


def test_view_of_a_library(library, capsys):
    assert main(["view", str(library)]) == 0
    page = (library / "view.html").read_text()
    assert "attitude-002" in page and "data:image/png;base64," in page
    assert "3 verified" in capsys.readouterr().out


@pytest.mark.parametrize("argv, match", [
    (["--initial-attitudes", "grid:0"], "grid:0: N must be an integer >= 1"),
    (["--initial-attitudes", "grid:3", "--anchors", "5"], "--anchors"),
    (["--initial-attitudes", "grid:3", "--span", "200"], "--span"),
])
def test_family_bad_input_is_one_line(tmp_path, capsys, argv, match):
    assert main(["family", "planar3-flip", *argv, "--out", str(tmp_path / "lib")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and match in err


def test_family_refuses_a_directory_that_is_not_a_library(tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["family", "planar3-flip", "--initial-attitudes", "grid:3", "--out", str(tmp_path)]) == 2
    assert "not empty" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# the same plans on every executor
# --------------------------------------------------------------------------------------------

def _plans(directory) -> list:
    index = np.load(directory / INDEX_FILE)
    return [(Plan.read(directory / name).trajectory, float(t)) for name, t in zip(index["directory"], index["duration"])]


def _same_plans(a, b) -> None:
    for (ta, da), (tb, db) in zip(_plans(a), _plans(b), strict=True):
        assert abs(da - db) <= 1e-9
        assert np.array_equal(ta.theta, tb.theta) and np.array_equal(ta.quaternion, tb.quaternion)


def test_family_gives_the_same_plans_on_two_processes(library, problem, tmp_path):
    out = tmp_path / "two"
    build_family(problem, SolverSettings(), parse_attitudes("grid:3", problem, SPAN_DEG), out, jobs=2, plots=False)
    _same_plans(library, out)


def test_family_gives_the_same_plans_on_a_dask_cluster(library, problem, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as lc:
        out = tmp_path / "dask"
        build_family(problem, SolverSettings(), parse_attitudes("grid:3", problem, SPAN_DEG), out,
                     scheduler=lc.scheduler_address, plots=False)
    _same_plans(library, out)


def test_family_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "lib"
    assert main(["family", "planar3-flip", "--initial-attitudes", "grid:1", "--no-plots", "--out", str(out)]) == 0
    index = np.load(out / INDEX_FILE)
    assert list(index["directory"]) == ["attitude-000"] and index["success"].all()
    assert abs(index["duration"][0] - 3.0) < 1e-9 and not (out / "family.png").exists()
    assert "1 of 1 plans verified" in capsys.readouterr().out


# --------------------------------------------------------------------------------------------
# families over initial momenta too: a falling robot's reflex table
# --------------------------------------------------------------------------------------------

SPIN = np.array([0.0, 0.0, 0.002])   # planar3-spin's momentum: the straight robot drifts at 0.29 rad/s


@pytest.fixture(scope="module")
def spin_library(problem, tmp_path_factory):
    out = tmp_path_factory.mktemp("spins") / "lib"
    build_family(problem, SolverSettings(), parse_attitudes("grid:2", problem, SPAN_DEG), out, jobs=1,
                 momenta=np.array([[0.0, 0.0, 0.0], SPIN]), plots=True)
    return out


def test_family_over_attitudes_and_momenta(spin_library):
    lib = Library(spin_library)
    index = lib.index
    assert len(lib) == 4 and index.momentum.shape == (4, 3)
    np.testing.assert_array_equal(index.momentum, [[0, 0, 0], [0, 0, 0], SPIN, SPIN])   # momentum-major
    np.testing.assert_allclose(index.quaternion[:2], index.quaternion[2:])
    assert index.success.all()
    for k, name in enumerate(index.directory):
        summary = json.loads((spin_library / str(name) / "summary.json").read_text())
        # each plan was solved and verified with its own momentum, conserved along its replay
        assert np.allclose(summary["initial_momentum"], index.momentum[k])
        assert summary["verification"]["momentum_drift"] < 1e-9
        parent = int(index.parent[k])
        assert parent < 0 or np.array_equal(index.momentum[parent], index.momentum[k])
    # the drift about the turn's axis helps the flip: the spinning robot is faster from both attitudes
    assert np.all(index.duration[2:] < index.duration[:2] - 0.3)
    assert (spin_library / "family.png").stat().st_size > 10_000
    table = (spin_library / "family.md").read_text().splitlines()
    rows = [line for line in table if line.startswith("| attitude-")]
    assert len(rows) == 4 and rows[3].split(" | ")[2] == "0, 0, 0.002" and all("verified" in r for r in rows)


def test_library_answers_a_momentum_between_its_own(spin_library):
    lib = Library(spin_library)
    result = lib.plan(_z(-3.0), momentum=0.9 * SPIN)
    assert result.success and result.verification.attitude_error_deg < 0.01
    assert np.allclose(result.initial_momentum, 0.9 * SPIN)
    assert result.params["library"]["member_momentum"] == pytest.approx(SPIN.tolist())
    # with no momentum asked, the scenario's own (zero) decides
    assert np.array_equal(lib.index.momentum[lib.nearest(_z(-3.0))], np.zeros(3))


def test_solve_with_an_initial_momentum_from_a_library(spin_library, tmp_path, capsys):
    out = tmp_path / "spun"
    assert main(["solve", "planar3-flip", "--initial-attitude", "0,0,4", "--initial-momentum", "0,0,0.0021",
                 "--library", str(spin_library), "--no-plots", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"] and np.allclose(summary["initial_momentum"], [0, 0, 0.0021])
    assert summary["params"]["library"]["member"] == "attitude-003"   # +10 deg, spinning
    capsys.readouterr()


@pytest.mark.parametrize("argv, match", [
    (["--initial-momenta", "0,0"], "--initial-momenta: '0,0' is not three finite numbers"),
    (["--initial-momenta", "0,0,1;0,0,1"], "momenta 1 and 2 are the same"),
    (["--initial-momenta", "missing.csv"], "no such momentum file"),
])
def test_family_momenta_bad_input_is_one_line(tmp_path, capsys, argv, match):
    assert main(["family", "planar3-flip", "--initial-attitudes", "grid:1", *argv, "--out", str(tmp_path / "l")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err


def test_momenta_from_a_csv_file(problem, tmp_path):
    from ocp.tools.library import parse_momenta

    path = tmp_path / "spins.csv"
    path.write_text("Lx,Ly,Lz\n0,0,0\n0,0,0.002\n", encoding="utf-8")
    np.testing.assert_array_equal(parse_momenta(str(path), problem), [[0, 0, 0], SPIN])
    np.testing.assert_array_equal(parse_momenta(None, problem), [problem.initial_momentum])
    path.write_text("0,0,0\n0,0\n", encoding="utf-8")
    with pytest.raises(InputError, match="line 2"):
        parse_momenta(str(path), problem)


def test_family_figure_has_a_panel_per_momentum_on_two_axes():
    from ocp.tools.library import LibraryIndex
    from ocp.viz.family import family_figure

    offsets = np.radians([[-10, -10, 0], [10, 10, 0]] * 3, dtype=float)
    momentum = np.repeat([[0, 0, 0], [0.02, 0, 0], [0, 0.02, 0]], 2, axis=0).astype(float)
    index = LibraryIndex(np.tile([1.0, 0, 0, 0], (6, 1)), offsets, np.array([4.3, 4.4, 3.9, 4.0, 4.1, np.nan]),
                         np.array([True] * 5 + [False]), np.full(6, 1e-4), np.array([f"attitude-{k:03d}" for k in range(6)]),
                         np.array([-1, 0, -1, 2, -1, 4]), np.ones(6), np.zeros((6, 3)), momentum)
    fig = family_figure(index, np.eye(3)[:2], "spatial")
    panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert len(panels) == 3
    assert [ax.get_title() for ax in panels] == ["L = (0, 0, 0) N m s", "L = (0.02, 0, 0) N m s", "L = (0, 0.02, 0) N m s"]
    assert "5 of 6 verified" in fig._suptitle.get_text()
