"""``ocp.solver.executor.run_tasks``: the same results, in task order, in one process, in local processes and
on a Dask cluster (a ``LocalCluster`` started here); multi-start and the studies give identical numbers
(same seeds) whichever executor ran them; a bad ``--scheduler`` is a one-line error, exit code 2."""

import math
import socket
import sys
import time

import numpy as np
import pytest

from ocp.tools import studies
from ocp.cli import main
from ocp.errors import InputError
from ocp.solver.executor import run_tasks
from ocp.solver.multistart import solve_multistart
from ocp.model.robot import load_robot
from ocp.problem.scenario import load_scenario
from ocp.solver.solve import SolverSettings


def _late_square(x: int) -> int:
    """A task that finishes later the smaller it is (so completion order is not task order)."""
    time.sleep(0.05 * (3 - x))
    return x * x


def _threads(_: int) -> int:
    from ocp.transcription.derivatives import eval_threads
    return eval_threads()


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    # any free port for its web server: two xdist workers may each start a cluster
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as lc:
        yield lc.scheduler_address


def _closed_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


# --------------------------------------------------------------------------------------------
# run_tasks semantics
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("jobs", [1, 2])
def test_results_in_task_order_with_progress(jobs):
    seen = []
    assert run_tasks(_late_square, [0, 1, 2, 3], jobs=jobs, progress=seen.append) == [0, 1, 4, 9]
    assert [d.done for d in seen] == [1, 2, 3, 4] and {d.total for d in seen} == {4}
    assert sorted(d.index for d in seen) == [0, 1, 2, 3]
    assert all(d.value == [0, 1, 4, 9][d.index] for d in seen)
    assert run_tasks(_late_square, [], jobs=jobs) == []


def test_worker_processes_evaluate_derivatives_on_one_thread(monkeypatch):
    monkeypatch.setenv("REORIENT_THREADS", "3")       # inherited by the workers; their setting wins
    assert run_tasks(_threads, [0, 1, 2], jobs=2) == [1, 1, 1]
    assert run_tasks(_threads, [0], jobs=1) == [3]   # this process keeps its own count


@pytest.mark.parametrize("jobs", [1, 2])
def test_reorient_errors_come_back_other_errors_stop(jobs):
    seen = []
    out = run_tasks(load_robot, ["planar3", "nosuchrobot", "spatial4"], jobs=jobs, progress=seen.append)
    assert [r.name for r in (out[0], out[2])] == ["planar3", "spatial4"]
    assert isinstance(out[1], InputError) and "nosuchrobot" in str(out[1])
    assert [d.failed for d in sorted(seen, key=lambda d: d.index)] == [False, True, False]
    with pytest.raises(ValueError, match="math domain error"):  # a bug, not a failed task
        run_tasks(math.sqrt, [4.0, -1.0], jobs=jobs)


def test_bad_executor_arguments():
    with pytest.raises(InputError, match="jobs"):
        run_tasks(abs, [1], jobs=0)
    with pytest.raises(InputError, match="not a Dask scheduler address"):
        run_tasks(abs, [1], scheduler="nonsense")
    started = time.perf_counter()
    address = f"tcp://127.0.0.1:{_closed_port()}"
    with pytest.raises(InputError, match=f"cannot reach a Dask scheduler at {address}"):
        run_tasks(abs, [1], scheduler=address, timeout_s=1.0)
    assert time.perf_counter() - started < 10


def test_scheduler_without_dask_names_the_fix(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if Dask were not installed
    with pytest.raises(InputError, match=r"pip install 'reorient\[dask\]'"):
        run_tasks(abs, [1], scheduler="tcp://127.0.0.1:8786")
    assert run_tasks(abs, [-1, 2], jobs=1) == [1, 2]  # the local executors never need it


# --------------------------------------------------------------------------------------------
# Through a local Dask cluster
# --------------------------------------------------------------------------------------------

def test_dask_cluster_gives_the_local_results(cluster, tmp_path, capsys):
    seen = []
    assert run_tasks(_late_square, [0, 1, 2, 3], scheduler=cluster, progress=seen.append) == [0, 1, 4, 9]
    assert [d.done for d in seen] == [1, 2, 3, 4]
    out = run_tasks(load_robot, ["planar3", "nosuchrobot"], scheduler=cluster)
    assert out[0].name == "planar3" and isinstance(out[1], InputError) and "nosuchrobot" in str(out[1])
    with pytest.raises(ValueError, match="math domain error"):
        run_tasks(math.sqrt, [4.0, -1.0], scheduler=cluster)

    # A seeded Monte-Carlo study: every perturbed robot drawn here, replayed on the workers.
    planar = load_scenario("planar3-flip")
    from baselines.sinusoid import plan_sinusoid
    from ocp.check.verify import verify
    plan = verify(plan_sinusoid(planar.robot, planar.limits, planar.initial_quaternion, planar.turn_axis_world,
                                np.radians(30.0), theta0=planar.joint_start, amplitudes=[-1.9971, 1.9971],
                                omega=2.0433, ratio=2.0), planar)
    local = studies.parameters_study(planar, {"sinusoid": plan}, relative_error=0.05, samples=3, seed=1)
    remote = studies.parameters_study(planar, {"sinusoid": plan}, relative_error=0.05, samples=3, seed=1,
                                      scheduler=cluster)
    np.testing.assert_array_equal(remote.errors["sinusoid"], local.errors["sinusoid"])
    np.testing.assert_array_equal(remote.factors, local.factors)
    assert remote.nominal == local.nominal

    # The CLI: the same CSV from one process, two processes and the cluster.
    csvs = []
    for where in ([], ["--jobs", "2"], ["--scheduler", cluster]):
        out_dir = tmp_path / f"amplitude{len(csvs)}"
        assert main(["study", "amplitude", "--points", "3", "--range", "1.9,2.0", *where, "--out", str(out_dir)]) == 0
        csvs.append((out_dir / "amplitude.csv").read_text())
    assert csvs[0] == csvs[1] == csvs[2]
    assert "study amplitude: 3/3" in capsys.readouterr().err


def test_multistart_same_best_with_every_executor(cluster):
    problem = load_scenario("planar3-flip")
    settings = SolverSettings(nodes=40, max_refinements=0)
    runs = {"1 process": solve_multistart(problem, settings, starts=2, jobs=1),
            "2 processes": solve_multistart(problem, settings, starts=2, jobs=2),
            "dask": solve_multistart(problem, settings, starts=2, scheduler=cluster)}
    best, spread = runs["1 process"]
    assert best.success
    # the best is the shortest verified start
    k_best = min((s for s in spread if s["success"]), key=lambda s: s["duration"])["start"]
    assert best.duration == spread[k_best]["duration"]
    for name, (other, other_spread) in runs.items():
        assert other.success, name
        assert other.duration == pytest.approx(best.duration, abs=1e-12), name
        assert other.params["warm_start"] == best.params["warm_start"], name
        assert best.params["warm_start"] == spread[k_best]["warm_start"] + ", screened"  # refined from its screening
        assert [s["duration"] for s in other_spread] == pytest.approx([s["duration"] for s in spread], abs=1e-12)
        for field in ("t", "theta", "dtheta", "ddtheta", "quaternion"):
            np.testing.assert_allclose(getattr(other, field), getattr(best, field), rtol=0, atol=1e-12,
                                       err_msg=f"{name}: {field}")


# --------------------------------------------------------------------------------------------
# The CLI
# --------------------------------------------------------------------------------------------

def test_unreachable_scheduler_exits_2_with_one_line(tmp_path, capsys):
    address = f"tcp://127.0.0.1:{_closed_port()}"
    assert main(["bench", "--scenarios", "planar3-flip", "--scheduler", address, "--out", str(tmp_path / "b.md")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and address in err and "dask scheduler" in err, err
    assert not (tmp_path / "b.md").exists()
    assert main(["study", "amplitude", "--scheduler", "nonsense", "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("reorient: error:") and "nonsense" in err[-1] and "Traceback" not in "".join(err)
    assert main(["solve", "planar3-flip", "--scheduler", address, "--out", str(tmp_path / "o")]) == 2
    assert "add --starts" in capsys.readouterr().err
