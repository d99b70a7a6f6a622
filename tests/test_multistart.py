"""Multi-start: the seeded starts differ; the CLI (1, 2 workers and Dask: see test_executor.py)."""

import json


from ocp.cli import main
from ocp.solver.multistart import start_guess
from ocp.problem.scenario import load_scenario


def test_starts_differ():
    problem = load_scenario("planar3-flip")
    guesses = [start_guess(problem, k, seed=0) for k in range(10)]
    assert len({g.source for g in guesses}) == 10
    assert {"-180 deg" in guesses[0].source, "-180 deg" in guesses[1].source} == {True, False}  # both ways round
    assert "gait plan" in guesses[2].source and guesses[2].plan is not None and guesses[2].plan.success
    for k, scale in ((3, "85%"), (4, "85%"), (5, "100%"), (7, "70%")):
        assert "sinusoid" in guesses[k].source and scale in guesses[k].source
    # smaller amplitudes: more cycles (the turn per cycle shrinks faster than the amplitude)
    cycles = [int(guesses[k].source.split(" cycles")[0].split()[-1]) for k in (5, 3, 7)]
    assert cycles[0] < cycles[1] < cycles[2]
    assert "loops" in guesses[9].source
    assert guesses[9].duration > guesses[0].duration   # start 9 has one extra (smaller) loop


def test_multistart_cli(tmp_path, capsys):
    code = main(["solve", "planar3-flip", "--starts", "2", "--nodes", "40", "--no-plots", "--out", str(tmp_path)])
    summary = json.loads((tmp_path / "summary.json").read_text())
    spread = summary["params"]["multistart"]["spread"]
    assert code == 0 and summary["params"]["multistart"]["starts"] == 2 and len(spread) == 2
    assert all(entry["screened"]["success"] for entry in spread)
    # both screened starts were refined and verified; the best is what was kept
    assert min(entry["duration"] for entry in spread) == summary["duration"]
    assert main(["solve", "planar3-flip", "--starts", "2", "--warm-start", "sinusoid", "--out", str(tmp_path)]) == 2
