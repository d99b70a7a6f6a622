"""Multi-start: seeded starts in parallel processes give the same best plan as in one process."""

import json

import pytest

from ocp.cli import main
from ocp.multistart import solve_multistart, start_guess
from ocp.scenario import load_scenario
from ocp.solve import SolverSettings


def test_same_best_with_one_and_two_workers():
    problem = load_scenario("planar3-flip")
    settings = SolverSettings(nodes=40, max_refinements=1)
    one, spread_one = solve_multistart(problem, settings, starts=3, jobs=1)
    two, spread_two = solve_multistart(problem, settings, starts=3, jobs=2)
    assert one.success and two.success
    assert one.duration == pytest.approx(two.duration, rel=1e-9)
    assert [s["duration"] for s in spread_one] == pytest.approx([s["duration"] for s in spread_two], rel=1e-9)
    # the best is the shortest verified start
    assert one.duration == pytest.approx(min(s["duration"] for s in spread_one if s["success"]), rel=1e-12)


def test_starts_differ():
    problem = load_scenario("planar3-flip")
    guesses = [start_guess(problem, k, seed=0) for k in range(5)]
    assert len({g.source for g in guesses}) == 5
    assert {"-180 deg" in guesses[0].source, "-180 deg" in guesses[1].source} == {True, False}  # both ways round
    assert "sinusoid" in guesses[2].source and "sinusoid" in guesses[3].source
    assert "loops" in guesses[4].source
    assert guesses[4].duration > guesses[0].duration   # start 4 has one extra (smaller) loop


def test_multistart_cli(tmp_path, capsys):
    code = main(["solve", "planar3-flip", "--starts", "2", "--nodes", "40", "--no-plots", "--out", str(tmp_path)])
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert code == 0 and summary["params"]["multistart"]["starts"] == 2
    assert len(summary["params"]["multistart"]["spread"]) == 2
    assert main(["solve", "planar3-flip", "--starts", "2", "--warm-start", "sinusoid", "--out", str(tmp_path)]) == 2
