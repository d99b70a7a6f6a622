"""``reorient bench --scaling``: the slope fit against exact power laws, a tiny sweep's files, CLI input checks.

The tiny sweep (N in (20, 40) on planar3-flip, 3- and 4-link chains) checks the plumbing, not
the numbers: every time positive, the CSV's columns, the figure written. It runs once
(module-scoped fixture, about 10 s on one core).
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from ocp.cli import main
from ocp.errors import InputError
from ocp.tools.scaling import (CSV_COLUMNS, ScalingConfig, ScalingPoint, ScalingStudy, fit_points, fit_power_law,
                         run_scaling, scaling_report, write_scaling)
from ocp.solver.solve import SolverSettings

PNG = b"\x89PNG\r\n\x1a\n"
# Plumbing, not numbers: chains whose 3- and 4-link turns solve in a few seconds on one coarse
# mesh (seed 0's 3-link chain takes ~50 s with the default settings: a slow 6.5 s plan refined to
# 176 intervals), and a tolerance that 20 intervals meet, so the links points count in the fits.
TINY_SEED = 1
TINY_SETTINGS = SolverSettings(nodes=30, max_refinements=0, tolerance_deg=1.0)


@pytest.mark.parametrize("exponent, prefactor", [(1.0, 2.0), (1.3, 0.004), (-0.5, 7.0), (2.7, 1e-6)])
def test_power_law_fit_recovers_an_exact_exponent(exponent, prefactor):
    x = np.array([25, 50, 100, 200, 400, 800], float)
    slope, c = fit_power_law(x, prefactor * x ** exponent)
    assert abs(slope - exponent) <= 1e-12
    assert c == pytest.approx(prefactor, rel=1e-10)


def test_power_law_fit_is_least_squares_in_log_log():
    x = np.array([3.0, 4.0, 5.0, 6.0])
    noise = np.array([0.1, -0.1, -0.1, 0.1])
    slope, _ = fit_power_law(x, 5.0 * x ** 2 * np.exp(noise))
    expected = np.polyfit(np.log(x), np.log(5.0 * x ** 2) + noise, 1)[0]
    assert slope == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("x, y, needle", [([1.0], [1.0], "2 distinct"), ([2.0, 2.0], [1.0, 3.0], "2 distinct"),
                                          ([1.0, 2.0], [1.0, 0.0], "positive"), ([1.0, 2.0], [1.0], "same length")])
def test_power_law_fit_rejects_bad_data(x, y, needle):
    with pytest.raises(InputError, match=needle):
        fit_power_law(x, y)


def _point(sweep: str, x: int, solve_s: float, converged: bool = True, verified: bool = True) -> ScalingPoint:
    return ScalingPoint(sweep=sweep, problem="p", n_links=x if sweep == "links" else 3, n_joints=2,
                        nodes=x if sweep == "intervals" else 40, degree=3, guess_s=0.0, build_s=0.01, solve_s=solve_s,
                        rest_s=0.1, wall_s=solve_s + 0.11, iterations=10, ipopt_runs=1, eval_s=solve_s / 2,
                        ipopt_internal_s=solve_s / 2, status="Solve_Succeeded", converged=converged,
                        verified=verified, duration_s=1.0, attitude_error_deg=0.001)


def test_failed_points_are_left_out_of_the_fit_and_named():
    # intervals: a failure is a run that did not converge (not verifying on a coarse mesh still counts)
    pts = [_point("intervals", n, 1e-3 * n ** 1.2, verified=n > 25) for n in (25, 50, 100)]
    pts.append(_point("intervals", 200, 1e3, converged=False))
    fit = fit_points("solve time vs N", pts, lambda p: p.solve_s)
    assert abs(fit.slope - 1.2) <= 1e-12 and fit.points == 3 and fit.excluded == ("N=200",)
    # links: a failure is a plan that did not verify
    pts = [_point("links", n, 0.5 * n ** 3, verified=n != 5) for n in (3, 4, 5, 6)]
    fit = fit_points("solve time vs links", pts, lambda p: p.solve_s)
    assert abs(fit.slope - 3.0) <= 1e-12 and fit.excluded == ("n=5",)
    lone = fit_points("x", pts[:1], lambda p: p.solve_s)
    assert math.isnan(lone.slope) and lone.points == 1


@pytest.mark.parametrize("changes, fld", [({"intervals": (1, 40)}, "intervals"), ({"intervals": (20, 20)}, "intervals"),
                                          ({"links": (2,)}, "links"), ({"links": (3.5,)}, "links"),
                                          ({"intervals": (), "links": ()}, "intervals"), ({"seed": -1}, "seed"),
                                          ({"turn_deg": 0.0}, "turn_deg"), ({"axis": (0, 0, 0)}, "axis")])
def test_config_validation_names_the_field(changes, fld):
    with pytest.raises(InputError) as info:
        ScalingConfig(**changes)
    assert info.value.field == fld


def test_config_sorts_and_normalises():
    cfg = ScalingConfig(intervals=(40, 20), links=(4, 3), axis=(0.0, 2.0, 0.0))
    assert cfg.intervals == (20, 40) and cfg.links == (3, 4) and cfg.axis == (0.0, 1.0, 0.0)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> tuple[ScalingStudy, list, list[str]]:
    lines: list[str] = []
    config = ScalingConfig(intervals=(20, 40), links=(3, 4), seed=TINY_SEED, settings=TINY_SETTINGS)
    study = run_scaling(config, progress=lines.append)
    out = tmp_path_factory.mktemp("scaling")
    files = write_scaling(study, out, "reorient bench --scaling --intervals 20 40 --links 3 4")
    return study, files, lines


def test_tiny_sweep_writes_the_csv_with_positive_times(tiny):
    study, files, _ = tiny
    csv_path = files[0]
    assert csv_path.name == "scaling.csv"
    with csv_path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames) == CSV_COLUMNS
        rows = list(reader)
    assert [(r["sweep"], r["N"] if r["sweep"] == "intervals" else r["n_links"]) for r in rows] == [
        ("intervals", "20"), ("intervals", "40"), ("links", "3"), ("links", "4")]
    for r in rows:
        assert r["converged"] == "true", r
        for key in ("build_s", "solve_s", "wall_s", "s_per_iteration", "eval_s", "ipopt_internal_s", "duration_s"):
            assert float(r[key]) > 0, (key, r)
        assert int(r["iterations"]) > 0
        assert float(r["wall_s"]) >= float(r["solve_s"]) + float(r["build_s"])
        assert float(r["eval_s"]) <= float(r["solve_s"])
    links = [r for r in rows if r["sweep"] == "links"]
    assert [int(r["n_joints"]) for r in links] == [2, 3]
    assert all(r["verified"] == "true" and float(r["attitude_error_deg"]) <= TINY_SETTINGS.tolerance_deg for r in links)
    # the intervals sweep is one IPOPT run on exactly N intervals
    assert all(p.ipopt_runs == 1 and p.nodes == n for p, n in zip(study.intervals, (20, 40)))


def test_tiny_sweep_reports_slopes_and_progress(tiny):
    study, files, lines = tiny
    names = [f.name for f in study.fits]
    assert names == ["solve time vs N", "time per iteration vs N", "iterations vs N", "solve time vs links",
                     "wall time vs links"]
    assert all(math.isfinite(f.slope) and f.points == 2 for f in study.fits)
    assert any(line.startswith("scaling: N=40 (2/2)") for line in lines)
    assert any(line.startswith("scaling: n=4 (2/2)") for line in lines)
    report = scaling_report(study)
    assert "solve time vs N: slope" in report and "not measured" in report  # no 10-link point here
    md = files[1].read_text(encoding="utf-8")
    assert "`reorient bench --scaling --intervals 20 40 --links 3 4`" in md and "Fitted log-log slopes" in md


def test_tiny_sweep_writes_the_figure(tiny):
    png = tiny[1][2]
    assert png.name == "scaling.png"
    data = png.read_bytes()
    assert data[:8] == PNG and len(data) > 10_000


@pytest.mark.parametrize("args, needle", [
    (["--scaling", "--intervals", "1", "40"], "--intervals"),
    (["--scaling", "--intervals", "20", "x"], "invalid int"),
    (["--scaling", "--links", "2", "3"], "--links"),
    (["--scaling", "--intervals", "--links"], "at least one"),
    (["--scaling", "--seed", "-1"], "--seed"),
    (["--scaling", "--repeat", "2"], "--repeat"),
    (["--scaling", "--scenarios", "planar3-flip", "spatial4-flip"], "one scenario"),
    (["--intervals", "20"], "needs --scaling"),
    (["--scaling", "--scenarios", "nosuchscenario", "--links"], "nosuchscenario"),
])
def test_bench_scaling_bad_input_exits_2_with_one_line(args, needle, capsys, tmp_path):
    assert main(["bench", *args, "--out-dir", str(tmp_path / "out")] if "--scaling" in args
                else ["bench", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_bench_scaling_cli_writes_files_and_prints_slopes(tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["bench", "--scaling", "--intervals", "20", "30", "--links", "--out-dir", str(out)]) == 0
    printed = capsys.readouterr()
    assert "solve time vs N: slope" in printed.out and "scaling: N=30 (2/2)" in printed.err
    assert sorted(f.name for f in out.iterdir()) == ["scaling.csv", "scaling.md", "scaling.png"]
    assert "`reorient bench --scaling --intervals 20 30 --links --out-dir" in (out / "scaling.md").read_text()
