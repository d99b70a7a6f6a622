"""The on-disk cache (:mod:`ocp.cache`, :mod:`ocp.transcription.compiled`): an entry is the same bits whichever
process computed it, with any BLAS thread count, and whether it was just computed or read back;
two processes racing on an empty cache plan the same as a third on the warm cache; a damaged
entry (truncated, a key missing, an array of the wrong shape, a truncated library) is computed
again and replaced; one process at a time computes an entry, and none waits forever."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import ocp
import ocp.cache as cache
import ocp.warmstart.gait as gait_module
import ocp.model.reach as reach
import ocp.warmstart.loops as loops
from ocp.solver.bound import CERTIFIED, Bound, _cached_certified
from ocp.transcription.compiled import compile_functions, find_compiler, library_complete
from ocp.problem.scenario import load_scenario

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
ROOT = Path(ocp.__file__).resolve().parents[1]


@pytest.fixture
def empty_cache(tmp_path, monkeypatch):
    """A private empty cache, and no entries memoised in this process."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("REORIENT_CACHE_DIR", str(folder))
    for memo in (loops._cached_search, reach._reachable):
        memo.cache_clear()
    yield folder
    for memo in (loops._cached_search, reach._reachable):
        memo.cache_clear()


def _leftovers(folder: Path) -> list[Path]:
    """Temporary files and folders that a finished write should not leave behind."""
    return [p for p in folder.rglob("*") if p.name.endswith(".tmp") or (p.is_dir() and p.name.startswith("tmp"))]


# --------------------------------------------------------------------------------------------
# Processes racing on an empty cache
# --------------------------------------------------------------------------------------------

# Screens multi-start's start 1 of planar3-flip (its loop search, seed 1, is the one whose last
# bits the BLAS thread count changes: omega 3.5090251964 on one thread, 3.5090081069 on two)
# on 40 intervals, with compiled derivatives: the loop cache, the compiled loop-turn function and
# derivative library are all made by whichever process gets there first. "task": inside
# run_tasks (BLAS on one thread); "plain": a direct call with two BLAS threads, as a script does.
RACER = """
import sys, time
from pathlib import Path
import numpy as np
from ocp.solver.executor import run_tasks
from ocp.solver.multistart import start_guess
from ocp.problem.scenario import load_scenario
from ocp.solver.solve import SolverSettings, screen

def plan(_=None):
    problem = load_scenario("planar3-flip")
    return screen(problem, SolverSettings(nodes=40, max_refinements=0, compile="auto"), start_guess(problem, 1, 0))

go, out, how = Path(sys.argv[1]), sys.argv[2], sys.argv[3]
while not go.exists():      # start the work together with the other racer
    time.sleep(0.01)
s = run_tasks(plan, [0])[0] if how == "task" else plan()
g = s.guess
np.savez(out, t=g.t, theta=g.theta, dtheta=g.dtheta, ddtheta=g.ddtheta, quaternion=g.quaternion,
         cost=s.cost, iterations=s.iterations)
"""


def _racer(tmp_path: Path, folder: Path, name: str, how: str, go: Path) -> tuple[subprocess.Popen, Path]:
    env = {**os.environ, "REORIENT_CACHE_DIR": str(folder), "OPENBLAS_NUM_THREADS": "2",
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    env.pop("REORIENT_COMPILE", None)
    out = tmp_path / f"{name}.npz"
    # cwd: not the checkout, whose ocp would come first on sys.path whatever PYTHONPATH says
    proc = subprocess.Popen([sys.executable, "-c", RACER, str(go), str(out), how], env=env, cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return proc, out


def _wait(proc: subprocess.Popen) -> None:
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-2000:]


@needs_cc
def test_racing_processes_on_an_empty_cache_plan_as_on_a_warm_one(tmp_path):
    folder = tmp_path / "cache"
    go = tmp_path / "go"
    racers = [_racer(tmp_path, folder, "task", "task", go), _racer(tmp_path, folder, "plain", "plain", go)]
    go.touch()
    for proc, _ in racers:
        _wait(proc)
    warm_proc, warm_out = _racer(tmp_path, folder, "warm", "plain", go)   # a later process, on the warm cache
    _wait(warm_proc)
    plans = {name: np.load(out) for name, out in [("task", racers[0][1]), ("plain", racers[1][1]), ("warm", warm_out)]}
    for name, plan in plans.items():
        for field in ("t", "theta", "dtheta", "ddtheta", "quaternion", "cost", "iterations"):
            np.testing.assert_array_equal(plan[field], plans["task"][field], err_msg=f"{name}: {field}")
    assert len(list((folder / "loops").glob("*.json"))) == 1
    libraries = list(folder.glob("reorient_*.so"))
    assert len(libraries) == 2 and all(library_complete(p) for p in libraries)   # loop turn, derivatives
    assert not _leftovers(folder)


# --------------------------------------------------------------------------------------------
# What a process computes is what the others read
# --------------------------------------------------------------------------------------------

def test_a_new_entry_is_used_as_read_back(empty_cache):
    # a lossy encoding makes the difference visible: the value returned is the decoded one
    first, computed = cache.cached_json("kind", "k", lambda: math.pi, lambda v: {"x": round(v, 3)},
                                        lambda d: float(d["x"]))
    again, computed_again = cache.cached_json("kind", "k", lambda: pytest.fail("computed twice"),
                                              lambda v: {"x": v}, lambda d: float(d["x"]))
    assert (first, computed, again, computed_again) == (3.142, True, 3.142, False)
    assert not cache.cached_json("kind", "other", lambda: 1.0, dict, dict, search=False)[0]


def test_the_loop_entry_does_not_depend_on_the_callers_blas_threads(empty_cache):
    from threadpoolctl import threadpool_limits

    problem = load_scenario("planar3-flip")
    with threadpool_limits(limits=2, user_api="blas"):
        two = loops.searched_loop(problem, 1)
    for entry in (empty_cache / "loops").glob("*.json"):
        entry.unlink()
    loops._cached_search.cache_clear()
    with threadpool_limits(limits=1, user_api="blas"):
        one = loops.searched_loop(problem, 1)
    assert one.omega == two.omega and one.turn_per_loop == two.turn_per_loop
    np.testing.assert_array_equal(one.a, two.a)
    np.testing.assert_array_equal(one.b, two.b)


# --------------------------------------------------------------------------------------------
# Damaged entries are computed again and replaced
# --------------------------------------------------------------------------------------------

LOOP = loops.FourierLoop(np.zeros(2), np.array([[1.5, 1.25]]), np.array([[-1.0, 0.75]]), 3.5, 1, 1.4)


@pytest.mark.parametrize("damage", [
    lambda text: text[:len(text) // 2],                                        # truncated
    lambda text: json.dumps({k: v for k, v in json.loads(text).items() if k != "omega"}),   # a key missing
    lambda text: json.dumps({**json.loads(text), "a": [[1.5, 1.25, 0.0]]}),    # three joints' coefficients
    lambda text: json.dumps({**json.loads(text), "theta0": "zero"}),           # not numbers
    lambda text: "[]",                                                         # not an object
])
def test_a_damaged_loop_entry_is_searched_again_and_replaced(empty_cache, monkeypatch, damage):
    calls = []
    monkeypatch.setattr(loops, "search_loop", lambda *args, **kwargs: calls.append(args) or LOOP)
    problem = load_scenario("planar3-flip")
    first = loops.searched_loop(problem, 0)
    (entry,) = (empty_cache / "loops").glob("*.json")
    sound = entry.read_text(encoding="utf-8")
    entry.write_text(damage(sound), encoding="utf-8")
    loops._cached_search.cache_clear()                 # as a new process would
    again = loops.searched_loop(problem, 0)
    assert len(calls) == 2 and entry.read_text(encoding="utf-8") == sound
    assert again.omega == first.omega == LOOP.omega
    np.testing.assert_array_equal(again.a, LOOP.a)


@pytest.mark.parametrize("text", ['{"status": ["clear", "reachable"', '{"closest": [], "boxes": 0}',
                                  '{"status": [], "closest": [], "boxes": 0}'])
def test_a_damaged_reach_entry_is_decided_again(empty_cache, monkeypatch, text):
    problem = load_scenario("solo12-righting")
    robot, limits, margin = problem.robot, problem.limits.position, problem.collision_margin
    pairs = len(reach.capsule_pairs(robot))
    made = reach.PairReach(("reachable",) * pairs, np.full(pairs, 0.5), 7)
    calls = []
    monkeypatch.setattr(reach, "_run", lambda *args: calls.append(args) or made)
    reach.reachable_pairs(robot, limits, margin)
    (entry,) = (empty_cache / "reach").glob("*.json")
    entry.write_text(text, encoding="utf-8")
    reach._reachable.cache_clear()
    again = reach.reachable_pairs(robot, limits, margin)
    assert len(calls) == 2 and again.status == made.status and again.boxes == 7
    assert json.loads(entry.read_text(encoding="utf-8"))["boxes"] == 7


def test_a_damaged_bound_entry_is_computed_again(empty_cache, monkeypatch):
    import ocp.solver.bound as bound_module

    made = Bound(seconds=2.5, kind=CERTIFIED, rate=1.25, angle=math.pi, detail={"cells": [4, 4]})
    calls = []
    monkeypatch.setattr(bound_module, "certified_bound", lambda problem, cells, progress: calls.append(cells) or made)
    problem = load_scenario("planar3-flip")
    fresh = _cached_certified(problem, 4, None)
    read = _cached_certified(problem, 4, None)
    assert len(calls) == 1 and fresh.seconds == read.seconds == 2.5
    assert "cached" not in fresh.detail and read.detail["cached"] is True
    (entry,) = (empty_cache / "bounds").glob("*.json")
    entry.write_text('{"seconds": 2.5, "rate": 1.25, "detail": {}}', encoding="utf-8")     # no angle
    assert _cached_certified(problem, 4, None).seconds == 2.5 and len(calls) == 2
    assert json.loads(entry.read_text(encoding="utf-8"))["angle"] == math.pi


def _gait(joints: int = 2, samples: int = 5) -> gait_module.Gait:
    t = np.linspace(0.0, 1.0, samples)
    theta = np.outer(np.sin(2 * np.pi * t), np.arange(1, joints + 1))
    quaternion = np.tile([1.0, 0.0, 0.0, 0.0], (samples, 1))
    return gait_module.Gait(axis_body=np.array([0.0, 0.0, 1.0]), period=1.0, turn=0.5,
                            holonomy=np.array([1.0, 0.0, 0.0, 0.0]), off_axis_deg=0.0, axis_constrained=False, t=t,
                            theta=theta, dtheta=theta, ddtheta=theta, quaternion=quaternion, intervals=4, degree=3,
                            resimulated={"turn_rad": 0.5}, starts=({"start": 0},), elapsed_s=1.5)


@pytest.mark.parametrize("damage", ["truncate", "shape", "meta"])
def test_a_damaged_gait_entry_is_searched_again(empty_cache, monkeypatch, damage):
    made = _gait()
    calls = []
    monkeypatch.setattr(gait_module, "fastest_gait", lambda *args: calls.append(args) or made)
    problem = load_scenario("planar3-flip")
    fresh = gait_module.cached_gait(problem, constrain_axis=False)
    assert fresh.elapsed_s == 1.5 and gait_module.cached_gait(problem, constrain_axis=False).elapsed_s == 0.0
    (entry,) = (empty_cache / "gaits").glob("*.npz")
    sound = entry.read_bytes()
    if damage == "truncate":
        entry.write_bytes(sound[:len(sound) // 2])
    elif damage == "shape":                 # a gait of a three-joint robot under this key
        entry.write_bytes(gait_module._gait_bytes(_gait(joints=3)))
    else:
        arrays = cache.npz_arrays(sound)
        meta = json.loads(str(arrays.pop("meta")))
        del meta["period"]
        entry.write_bytes(cache.npz_bytes(meta=json.dumps(meta), **arrays))
    assert gait_module.cached_gait(problem, constrain_axis=False, search=False) is None
    again = gait_module.cached_gait(problem, constrain_axis=False)
    assert len(calls) == 2 and again.period == made.period
    np.testing.assert_array_equal(again.theta, made.theta)
    assert gait_module._gait_of(entry.read_bytes(), 2).period == 1.0     # replaced by a sound entry


def _scaled(factor: float) -> ca.Function:
    """A small function of its own library (no other test loads it: a library is mapped once per path)."""
    x = ca.SX.sym("x", 3)
    return ca.Function(f"cache_test_{str(factor).replace('.', '_')}", [x], [ca.sin(x) * factor + ca.dot(x, x)])


@needs_cc
@pytest.mark.parametrize("damage", ["truncated", "no digest"])
def test_a_damaged_library_is_compiled_again_never_loaded(tmp_path, monkeypatch, damage):
    fn = _scaled(1.0 + (damage == "no digest"))
    monkeypatch.setenv("REORIENT_CACHE_DIR", str(tmp_path / "first"))
    sound = compile_functions([fn])
    assert not sound.cached and library_complete(sound.path)
    # another cache folder holds a cut copy (as a copy or a disk that filled up would leave it):
    # a different path, so it is not the library this process has already mapped
    folder = tmp_path / "second"
    folder.mkdir()
    path = folder / sound.path.name
    digest = sound.path.with_name(sound.path.name + ".sha256")
    if damage == "truncated":
        path.write_bytes(sound.path.read_bytes()[:sound.path.stat().st_size // 3])
        (folder / digest.name).write_bytes(digest.read_bytes())
    else:   # a library without its digest, as an interrupted write (or an older version) leaves it
        path.write_bytes(sound.path.read_bytes())
    monkeypatch.setenv("REORIENT_CACHE_DIR", str(folder))
    again = compile_functions([fn])
    assert not again.cached and again.path == path and library_complete(path)
    assert path.stat().st_size == sound.path.stat().st_size
    v = np.array([0.3, -0.2, 0.9])
    np.testing.assert_array_equal(np.asarray(again.functions[0](v)), np.asarray(fn(v)))
    assert compile_functions([fn]).cached and not _leftovers(folder)


# --------------------------------------------------------------------------------------------
# One process at a time computes an entry
# --------------------------------------------------------------------------------------------

def test_a_waiting_process_reads_the_entry_of_the_one_computing_it(empty_cache):
    path = cache.cache_path("kind", "k", ".json")
    got = []
    with cache.entry_lock(path) as held:       # as another process computing the entry
        assert held
        waiter = threading.Thread(target=lambda: got.append(cache.cached_json(
            "kind", "k", lambda: pytest.fail("computed while another one was"), dict, dict)))
        waiter.start()
        assert cache.write_atomic(path, b'{"x": 1.5}')
    waiter.join(timeout=60)
    assert got == [({"x": 1.5}, False)]


def test_a_process_that_waited_too_long_computes_on_its_own(empty_cache, monkeypatch):
    path = cache.cache_path("kind", "k", ".json")
    monkeypatch.setattr(cache, "LOCK_TIMEOUT_S", 0.0)
    with cache.entry_lock(path, timeout_s=0.0):       # held by a process that hangs
        started = time.monotonic()
        value, computed = cache.cached_json("kind", "k", lambda: {"x": 2.0}, dict, dict)
        assert (value, computed) == ({"x": 2.0}, True) and time.monotonic() - started < 30
    assert json.loads(path.read_text(encoding="utf-8")) == {"x": 2.0}


def test_without_file_locks_the_cache_still_works(empty_cache, monkeypatch):
    monkeypatch.setitem(sys.modules, "fcntl", None)       # import fcntl -> ImportError, as off POSIX
    with cache.entry_lock(cache.cache_path("kind", "k", ".json")) as held:
        assert not held
    assert cache.cached_json("kind", "k", lambda: {"x": 3.0}, dict, dict) == ({"x": 3.0}, True)
    assert cache.cached_json("kind", "k", lambda: {"x": 4.0}, dict, dict) == ({"x": 3.0}, False)


def test_concurrent_writes_leave_one_whole_entry(tmp_path):
    path = tmp_path / "entry.json"
    texts = [json.dumps({"writer": k, "pad": "x" * 50_000}).encode() for k in range(8)]
    threads = [threading.Thread(target=lambda k=k: [cache.write_atomic(path, texts[k]) for _ in range(20)])
               for k in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert path.read_bytes() in texts and not _leftovers(tmp_path)


def test_a_read_only_cache_only_costs_the_computation(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    folder.write_text("not a folder", encoding="utf-8")   # nothing can be written under it
    monkeypatch.setenv("REORIENT_CACHE_DIR", str(folder))
    assert cache.cached_json("kind", "k", lambda: {"x": 5.0}, dict, dict) == ({"x": 5.0}, True)
