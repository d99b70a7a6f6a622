"""Scenario TOML files (ocp/problem/scenario.py): built-ins, the format's options and its error messages.

No solving: every test only parses and validates. Invalid cases write a small scenario under
``tmp_path`` and check that :func:`load_scenario` raises :class:`InputError` whose message is
one line naming the file and the exact field.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from ocp.errors import InputError, RobotFileError
from ocp.problem import ReorientationProblem
from ocp.model.robot import builtin_robots, load_robot
from ocp.model.rotations import quat_from_euler_xyz
from ocp.problem.scenario import builtin_scenarios, load_scenario, parse_scenario
from ocp.check.simulate import eta_series

HALF_PI = math.pi / 2


def _same_attitude(q, ref) -> bool:
    q, ref = np.asarray(q, float), np.asarray(ref, float)
    return bool(np.allclose(q, ref, atol=1e-12) or np.allclose(q, -ref, atol=1e-12))


def _eta_start(problem: ReorientationProblem) -> float:
    return float(eta_series(problem.robot, problem.initial_quaternion[None],
                            problem.joint_start[None], problem.pointing)[0])


def _write(tmp_path: Path, body: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(body, encoding="utf-8")
    return path


BASE = """\
robot = "planar3"
target_attitude = [0, 0, 180]
"""


def _expect_error(tmp_path: Path, body: str, field: str | None, *, name: str = "case.toml",
                  contains: str = "") -> InputError:
    path = _write(tmp_path, body, name)
    with pytest.raises(InputError) as info:
        load_scenario(path)
    exc = info.value
    message = str(exc)
    assert "\n" not in message
    assert str(path) in message and exc.source == str(path)
    assert exc.field == field, message
    if field is not None:
        assert f"{path}: {field}: " in message
    assert contains in message
    return exc


# --------------------------------------------------------------------------------------------
# Built-ins
# --------------------------------------------------------------------------------------------


def test_builtin_list():
    assert builtin_scenarios() == ["astronaut-turn", "planar3-drop", "planar3-flip", "planar3-flip-limited",
                                   "planar3-ideal-flip", "planar3-ideal-flip-limited", "planar3-spin", "solo12-fall",
                                   "solo12-righting", "spatial4-flip"]


def test_scenarios_command_lists_every_builtin_with_its_description(capsys):
    import tomllib

    from ocp.cli import main
    from ocp.problem.scenario import scenario_directory
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split() == ["scenario", "robot", "description"]
    listed = [line.split()[0] for line in lines[1:] if line.strip() and not line[0].isdigit()]
    assert listed == builtin_scenarios()
    for name, line in zip(listed, lines[1:]):
        data = tomllib.loads((scenario_directory() / f"{name}.toml").read_text(encoding="utf-8"))
        assert data["description"] and line.split(maxsplit=2) == [name, data["robot"], data["description"]]
    assert lines[-1].startswith(f"{len(listed)} built-in scenarios, the files in {scenario_directory()}")


@pytest.mark.parametrize("name", ["planar3-flip", "planar3-flip-limited", "spatial4-flip"])
def test_builtin_files_cite_the_thesis(name):
    text = resources.files("ocp.scenarios").joinpath(f"{name}.toml").read_text(encoding="utf-8")
    section = {"planar3-flip": "2.1.2.2", "planar3-flip-limited": "2.1.2.3", "spatial4-flip": "2.1.2.5"}[name]
    assert text.startswith("#") and f"section {section}" in text.splitlines()[0]


def test_planar3_flip():
    p = load_scenario("planar3-flip")
    assert isinstance(p, ReorientationProblem) and p.name == "planar3-flip"
    assert p.robot == load_robot("planar3") and p.n_joints == 2
    assert _same_attitude(p.initial_quaternion, [1, 0, 0, 0])
    assert _same_attitude(p.target_quaternion, quat_from_euler_xyz([0, 0, math.pi]))
    np.testing.assert_array_equal(p.joint_start, [0.0, 0.0])
    np.testing.assert_array_equal(p.limits.position, [[-np.inf, np.inf]] * 2)
    np.testing.assert_array_equal(p.limits.velocity, [7.0, 7.0])
    np.testing.assert_array_equal(p.limits.acceleration, [300.0, 300.0])
    assert p.duration == (0.1, 200.0) and not p.is_fixed_duration
    assert p.objective == {"time": 1.0} and p.control == "acceleration" and p.jerk_limit is None
    np.testing.assert_array_equal(p.wrap, [False, False])
    assert p.pointing.body.shape == (3, 3) and p.pointing.target.shape == (3, 3)
    np.testing.assert_array_equal(p.pointing.body, [[0, 1, 0]] * 3)
    np.testing.assert_array_equal(p.pointing.target, [[0, -1, 0]] * 3)
    assert math.isclose(p.turn_angle, math.pi, rel_tol=1e-12)
    assert _eta_start(p) == pytest.approx(3.0, abs=1e-12)


def test_planar3_flip_limited():
    p = load_scenario("planar3-flip-limited")
    assert p.name == "planar3-flip-limited"
    np.testing.assert_array_equal(p.limits.position, [[-HALF_PI, HALF_PI]] * 2)
    np.testing.assert_array_equal(p.limits.velocity, [7.0, 7.0])
    assert _same_attitude(p.target_quaternion, quat_from_euler_xyz([0, 0, math.pi]))
    assert p.duration == (0.1, 200.0) and p.objective == {"time": 1.0}
    assert p.pointing.body.shape == (3, 3) and p.pointing.target.shape == (3, 3)
    assert _eta_start(p) == pytest.approx(3.0, abs=1e-12)


def test_spatial4_flip():
    p = load_scenario("spatial4-flip")
    assert p.name == "spatial4-flip" and p.robot == load_robot("spatial4") and p.n_joints == 3
    assert _same_attitude(p.initial_quaternion, quat_from_euler_xyz([0, 0, -HALF_PI]))
    assert _same_attitude(p.target_quaternion, quat_from_euler_xyz([0, 0, HALF_PI]))
    np.testing.assert_array_equal(p.joint_start, [HALF_PI, 0.0, HALF_PI])
    np.testing.assert_array_equal(p.limits.position, [[-np.inf, np.inf]] * 3)
    assert p.duration == (0.1, 200.0) and p.objective == {"time": 1.0}
    assert p.pointing.body.shape == (4, 3) and p.pointing.target.shape == (4, 3)
    np.testing.assert_array_equal(p.pointing.body, [[-1, 0, 0], [0, 1, 0], [0, 1, 0], [1, 0, 0]])
    np.testing.assert_array_equal(p.pointing.target, [[0, -1, 0]] * 4)
    # Every body vector points along +y in the start shape and attitude: eta = 4 (its maximum).
    assert _eta_start(p) == pytest.approx(4.0, abs=1e-12)
    # The start shape turned rigidly to the target meets every target: eta = 0 there.
    eta_target = eta_series(p.robot, p.target_quaternion[None], p.joint_start[None], p.pointing)[0]
    assert eta_target == pytest.approx(0.0, abs=1e-12)


# --------------------------------------------------------------------------------------------
# Format options
# --------------------------------------------------------------------------------------------


def test_robot_path_relative_to_scenario_file(tmp_path, monkeypatch):
    robots = tmp_path / "robots"
    robots.mkdir()
    src = resources.files("ocp.model.robots").joinpath("planar3.toml").read_text(encoding="utf-8")
    (robots / "my_arm.toml").write_text(src.replace('name = "planar3"', 'name = "my_arm"'), encoding="utf-8")
    scen_dir = tmp_path / "scen"
    scen_dir.mkdir()
    path = _write(scen_dir, 'robot = "../robots/my_arm.toml"\ntarget_attitude = [0, 0, 90]\n', "turn.toml")
    monkeypatch.chdir(tmp_path)  # not the scenario's directory: the path must not resolve from here
    p = load_scenario(path)
    assert p.robot.name == "my_arm" and p.robot == load_robot("planar3") and p.name == "turn"


def test_robot_file_errors_pass_through(tmp_path):
    (tmp_path / "bad_robot.toml").write_text("name = 3\n", encoding="utf-8")
    path = _write(tmp_path, 'robot = "bad_robot.toml"\ntarget_attitude = [0, 0, 90]\n')
    with pytest.raises(RobotFileError) as info:
        load_scenario(path)
    assert info.value.field == "name" and str(tmp_path / "bad_robot.toml") in str(info.value)


def test_defaults(tmp_path):
    p = load_scenario(_write(tmp_path, BASE))
    assert p.name == "case"
    assert _same_attitude(p.initial_quaternion, [1, 0, 0, 0])
    np.testing.assert_array_equal(p.joint_start, [0, 0])
    assert p.duration == (0.1, 200.0) and p.objective == {"time": 1.0}


def test_default_pointing_is_the_start_shape_turned_rigidly(tmp_path):
    # planar3-flip's explicit vectors are exactly the default ones
    p = load_scenario(_write(tmp_path, BASE))
    np.testing.assert_allclose(p.pointing.body, [[0, 1, 0]] * 3)
    np.testing.assert_allclose(p.pointing.target, [[0, -1, 0]] * 3, atol=1e-15)
    # bent start shape, spatial robot: eta is 0 once the start shape reaches the target attitude
    body = ('robot = "spatial4"\ninitial_attitude = [10, -20, 30]\ntarget_attitude = [0, 45, 90]\n'
            'joint_start = [0.3, -0.7, 1.1]\n')
    p = load_scenario(_write(tmp_path, body, "bent.toml"))
    assert p.pointing.body.shape == (4, 3) and p.pointing.target.shape == (4, 3)
    np.testing.assert_array_equal(p.pointing.body, [[0, 1, 0]] * 4)
    eta_t = eta_series(p.robot, p.target_quaternion[None], p.joint_start[None], p.pointing)[0]
    assert eta_t == pytest.approx(0.0, abs=1e-12)
    assert _eta_start(p) > 0.1


def test_quaternion_forms(tmp_path):
    body = ('robot = "planar3"\ninitial_quaternion = [2, 0, 0, 0]\n'
            'target_quaternion = [0, 0, 0, 3]\n')
    p = load_scenario(_write(tmp_path, body))
    np.testing.assert_allclose(p.initial_quaternion, [1, 0, 0, 0])
    np.testing.assert_allclose(p.target_quaternion, [0, 0, 0, 1])
    assert math.isclose(p.turn_angle, math.pi, rel_tol=1e-12)


def test_euler_angles_are_degrees_in_thesis_convention(tmp_path):
    body = 'robot = "planar3"\ninitial_attitude = [10, 20, 30]\ntarget_attitude = [-40, 50, -60]\n'
    p = load_scenario(_write(tmp_path, body))
    assert _same_attitude(p.initial_quaternion, quat_from_euler_xyz(np.radians([10, 20, 30])))
    assert _same_attitude(p.target_quaternion, quat_from_euler_xyz(np.radians([-40, 50, -60])))


def test_objective_table_and_fixed_duration(tmp_path):
    body = BASE + 'objective = {energy = 1.0, acceleration = 0.01}\nduration = 2\n'
    p = load_scenario(_write(tmp_path, body))
    assert p.objective == {"energy": 1.0, "acceleration": 0.01}
    assert p.duration == 2.0 and isinstance(p.duration, float) and p.is_fixed_duration


def test_time_and_energy_with_free_duration(tmp_path):
    p = load_scenario(_write(tmp_path, BASE + 'objective = {time = 1.0, energy = 0.01}\nduration = [0.5, 20]\n'))
    assert p.objective == {"time": 1.0, "energy": 0.01} and p.duration == (0.5, 20.0)


def test_jerk_control(tmp_path):
    body = BASE + 'control = "jerk"\njerk_limit = [5000.0, 4000]\nobjective = "jerk"\nduration = 1.5\n'
    p = load_scenario(_write(tmp_path, body))
    assert p.control == "jerk" and p.objective == {"jerk": 1.0}
    np.testing.assert_array_equal(p.jerk_limit, [5000.0, 4000.0])
    p = load_scenario(_write(tmp_path, BASE + 'control = "jerk"\njerk_limit = 5000\n', "one.toml"))
    np.testing.assert_array_equal(p.jerk_limit, [5000.0, 5000.0])


def test_wrap_forms(tmp_path):
    p = load_scenario(_write(tmp_path, BASE + "wrap = [true, false]\n"))
    np.testing.assert_array_equal(p.wrap, [True, False])
    p = load_scenario(_write(tmp_path, BASE + "wrap = true\n", "all.toml"))
    np.testing.assert_array_equal(p.wrap, [True, True])


def test_limit_overrides_reach_the_problem(tmp_path):
    body = BASE + 'joint_limits = "none"\nmax_velocity = [3.0, 4]\nmax_acceleration = 50\n'
    p = load_scenario(_write(tmp_path, body))
    np.testing.assert_array_equal(p.limits.position, [[-np.inf, np.inf]] * 2)
    np.testing.assert_array_equal(p.limits.velocity, [3.0, 4.0])
    np.testing.assert_array_equal(p.limits.acceleration, [50.0, 50.0])
    body = BASE + "joint_limits = [[-1, 2], [-inf, 0.5]]\nmax_velocity = 2.5\n"
    p = load_scenario(_write(tmp_path, body, "b.toml"))
    np.testing.assert_array_equal(p.limits.position, [[-1, 2], [-np.inf, 0.5]])
    np.testing.assert_array_equal(p.limits.velocity, [2.5, 2.5])
    np.testing.assert_array_equal(p.limits.acceleration, [300.0, 300.0])  # the robot's


def test_explicit_pointing(tmp_path):
    body = BASE + "[pointing]\nbody = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\ntarget = [[0, 1, 0], [1, 0, 0], [0, 0, 1]]\n"
    p = load_scenario(_write(tmp_path, body))
    np.testing.assert_array_equal(p.pointing.body, np.eye(3))
    np.testing.assert_array_equal(p.pointing.target, [[0, 1, 0], [1, 0, 0], [0, 0, 1]])


def test_parse_scenario_from_text(tmp_path):
    p = parse_scenario(BASE, source="inline", base_dir=tmp_path)
    assert p.name == "scenario" and p.n_joints == 2
    with pytest.raises(InputError) as info:
        parse_scenario(BASE + "bogus = 1\n", source="inline")
    assert str(info.value).startswith("inline: bogus: ")


# --------------------------------------------------------------------------------------------
# Errors: one line, naming the file and the exact field
# --------------------------------------------------------------------------------------------


def test_unknown_top_key(tmp_path):
    _expect_error(tmp_path, BASE + "speed = 3\n", "speed", contains="unknown key")


def test_unknown_pointing_key(tmp_path):
    body = BASE + "[pointing]\nbody = [[0, 1, 0]] \ntarget = [[0, -1, 0]]\nextra = 1\n"
    _expect_error(tmp_path, body, "pointing.extra", contains="unknown key")


@pytest.mark.parametrize("line, field", [
    ('robot = 3', "robot"),
    ('joint_start = "zero"', "joint_start"),
    ('joint_start = [0, "a"]', "joint_start[1]"),
    ('joint_start = [0, nan]', "joint_start[1]"),
    ('joint_limits = 5', "joint_limits"),
    ('joint_limits = [[-1, 1], "x"]', "joint_limits[1]"),
    ('joint_limits = [[-1, 1], [0, true]]', "joint_limits[1][1]"),
    ('max_velocity = "fast"', "max_velocity"),
    ('max_velocity = [1, -2]', "max_velocity[1]"),
    ('max_acceleration = 0', "max_acceleration"),
    ('duration = "long"', "duration"),
    ('duration = [1, 2, 3]', "duration"),
    ('objective = 1', "objective"),
    ('objective = {time = "a lot"}', "objective.time"),
    ('objective = {energy = -1}', "objective.energy"),
    ('control = 2', "control"),
    ('control = "velocity"', "control"),
    ('wrap = "yes"', "wrap"),
    ('wrap = [true, 1]', "wrap[1]"),
    ('description = 5', "description"),
    ('initial_attitude = [0, 0, inf]', "initial_attitude[2]"),
    ('initial_quaternion = [0, 0, 0, 0]', "initial_quaternion"),
])
def test_bad_type_or_value(tmp_path, line, field):
    body = line + "\ntarget_attitude = [0, 0, 1]\n" if field == "robot" else BASE + line + "\n"
    _expect_error(tmp_path, body, field)


@pytest.mark.parametrize("line, field", [
    ('joint_start = [0, 0, 0]', "joint_start"),
    ('initial_attitude = [0, 0]', "initial_attitude"),
    ('initial_quaternion = [1, 0, 0]', "initial_quaternion"),
    ('joint_limits = [[-1, 1], [0, 1, 2]]', "joint_limits[1]"),
    ('jerk_limit = [1, 2, 3]\ncontrol = "jerk"', "jerk_limit"),
    ('wrap = [true]', "wrap"),
    ('max_velocity = [1]', "max_velocity"),
])
def test_wrong_length(tmp_path, line, field):
    _expect_error(tmp_path, BASE + line + "\n", field)


def test_both_target_forms(tmp_path):
    _expect_error(tmp_path, BASE + "target_quaternion = [1, 0, 0, 0]\n", "target_quaternion",
                  contains="not both")


def test_both_initial_forms(tmp_path):
    body = BASE + "initial_attitude = [0, 0, 0]\ninitial_quaternion = [1, 0, 0, 0]\n"
    _expect_error(tmp_path, body, "initial_quaternion", contains="not both")


def test_no_target(tmp_path):
    _expect_error(tmp_path, 'robot = "planar3"\n', "target_attitude", contains="target_quaternion")


def test_no_robot(tmp_path):
    _expect_error(tmp_path, "target_attitude = [0, 0, 1]\n", "robot", contains="missing")


def test_unknown_robot_name(tmp_path):
    exc = _expect_error(tmp_path, 'robot = "nosuchbot"\ntarget_attitude = [0, 0, 1]\n', "robot")
    assert all(name in str(exc) for name in builtin_robots())


def test_missing_robot_file(tmp_path):
    _expect_error(tmp_path, 'robot = "robots/none.toml"\ntarget_attitude = [0, 0, 1]\n', "robot",
                  contains=str(tmp_path / "robots" / "none.toml"))


def test_bad_joint_limits_string(tmp_path):
    _expect_error(tmp_path, BASE + 'joint_limits = "tight"\n', "joint_limits", contains='"none"')


def test_joint_limits_count_mismatch(tmp_path):
    _expect_error(tmp_path, BASE + "joint_limits = [[-1, 1]]\n", "joint_limits", contains="needs 2")


def test_joint_limits_lo_not_below_hi(tmp_path):
    _expect_error(tmp_path, BASE + "joint_limits = [[-1, 1], [1, 1]]\n", "joint_limits[1]",
                  contains="lo < hi")


def test_pointing_wrong_number_of_vectors(tmp_path):
    body = BASE + "[pointing]\nbody = [[0, 1, 0], [0, 1, 0]]\ntarget = [[0, -1, 0], [0, -1, 0], [0, -1, 0]]\n"
    _expect_error(tmp_path, body, "pointing.body", contains="needs 3")


def test_pointing_bad_vector(tmp_path):
    body = BASE + "[pointing]\nbody = [[0, 1, 0], [0, 1, 0], [0, 1]]\ntarget = [[0, -1, 0], [0, -1, 0], [0, -1, 0]]\n"
    _expect_error(tmp_path, body, "pointing.body[2]")
    body = BASE + "[pointing]\nbody = [[0, 1, 0], [0, 1, 0], [0, 1, 0]]\n"
    _expect_error(tmp_path, body, "pointing.target", name="b.toml", contains="missing")


def test_objective_unknown_term(tmp_path):
    _expect_error(tmp_path, BASE + 'objective = "speed"\n', "objective", contains="unknown term")
    _expect_error(tmp_path, BASE + "objective = {time = 1.0, power = 2.0}\n", "objective.power",
                  name="t.toml", contains="unknown term")


def test_time_objective_needs_free_duration(tmp_path):
    # raised by ReorientationProblem, re-raised naming the scenario file
    _expect_error(tmp_path, BASE + 'objective = "time"\nduration = 3.0\n', "objective",
                  contains="free duration")


def test_joint_start_outside_limits(tmp_path):
    body = BASE + "joint_start = [0, 2.0]\njoint_limits = [[-1, 1], [-1, 1]]\n"
    _expect_error(tmp_path, body, "joint_start", contains="joint 2")


def test_problem_errors_keep_their_field(tmp_path):
    _expect_error(tmp_path, BASE + "duration = [5, 1]\n", "duration")
    _expect_error(tmp_path, BASE + "jerk_limit = 100\n", "jerk_limit", name="j.toml", contains="control")
    _expect_error(tmp_path, BASE + 'objective = "jerk"\nduration = 1\n', "objective", name="k.toml")
    _expect_error(tmp_path, BASE + "wrap = true\njoint_limits = [[-1, 1], [-1, 1]]\n", "wrap", name="w.toml")


def test_malformed_toml(tmp_path):
    _expect_error(tmp_path, BASE + "joint_start = [0, \n", None, contains="not valid TOML")


def test_missing_file(tmp_path):
    path = tmp_path / "absent.toml"
    with pytest.raises(InputError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{path}: ") and "no such file" in message


def test_unknown_builtin_lists_the_builtins():
    with pytest.raises(InputError) as info:
        load_scenario("planar3-somersault")
    message = str(info.value)
    assert "\n" not in message and message.startswith("planar3-somersault: ")
    assert all(name in message for name in builtin_scenarios())


def test_a_directory_named_like_a_builtin_does_not_hide_it(tmp_path, monkeypatch):
    # e.g. the output directory of an earlier `reorient solve solo12-righting --out solo12`
    monkeypatch.chdir(tmp_path)
    (tmp_path / "planar3").mkdir()
    (tmp_path / "planar3-flip").mkdir()
    from ocp.model.robot import load_robot
    assert load_robot("planar3").name == "planar3"
    assert load_scenario("planar3-flip").robot.name == "planar3"
