"""Multi-start: the seeded starts differ; the CLI (1, 2 workers and Dask: see test_executor.py)."""

import json


from ocp.cli import main
from ocp.multistart import start_guess
from ocp.scenario import load_scenario


def test_starts_differ():
    problem = load_scenario("planar3-flip")
    guesses = [start_guess(problem, k, seed=0) for k in range(9)]
    assert len({g.source for g in guesses}) == 9
    assert {"-180 deg" in guesses[0].source, "-180 deg" in guesses[1].source} == {True, False}  # both ways round
    for k, scale in ((2, "85%"), (3, "85%"), (4, "100%"), (6, "70%")):
        assert "sinusoid" in guesses[k].source and scale in guesses[k].source
    # smaller amplitudes: more cycles (the turn per cycle shrinks faster than the amplitude)
    cycles = [int(guesses[k].source.split(" cycles")[0].split()[-1]) for k in (4, 2, 6)]
    assert cycles[0] < cycles[1] < cycles[2]
    assert "loops" in guesses[8].source
    assert guesses[8].duration > guesses[0].duration   # start 8 has one extra (smaller) loop


def test_multistart_cli(tmp_path, capsys):
    code = main(["solve", "planar3-flip", "--starts", "2", "--nodes", "40", "--no-plots", "--out", str(tmp_path)])
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert code == 0 and summary["params"]["multistart"]["starts"] == 2
    assert len(summary["params"]["multistart"]["spread"]) == 2
    assert main(["solve", "planar3-flip", "--starts", "2", "--warm-start", "sinusoid", "--out", str(tmp_path)]) == 2
