"""Which capsule pairs the joint ranges can bring within the margin (:mod:`ocp.model.reach`).

The branch and bound either finds a configuration within the margin or proves there is none.
Checked here against brute force with the exact capsule distances of
:func:`ocp.model.collision.clearances` (themselves checked against coal in test_collision.py):
no shape sampled inside the ranges brings a pair declared ``clear`` within the margin, and every
pair declared ``reachable`` has a witness closer than the margin. The result is memoised on
disk; a second process reads the same verdicts, and an entry for another pair list is
recomputed.
"""

from __future__ import annotations

import numpy as np

import ocp.model.reach as reach
from ocp.cache import cache_key, cache_path
from ocp.model.collision import capsule_pairs, clearances
from ocp.problem.scenario import load_scenario


def _solo12():
    problem = load_scenario("solo12-righting")
    return problem.robot, problem.limits.position, problem.collision_margin


def test_clear_pairs_never_come_within_the_margin_and_reachable_ones_do(tmp_path, monkeypatch):
    monkeypatch.setenv("REORIENT_CACHE_DIR", str(tmp_path))
    reach._reachable.cache_clear()
    robot, limits, margin = _solo12()
    found = reach.reachable_pairs(robot, limits, margin)
    pairs = capsule_pairs(robot)
    status = np.array(found.status)
    assert len(status) == len(pairs) and {"clear", "reachable"} <= set(status)
    rng = np.random.default_rng(3)
    theta = rng.uniform(limits[:, 0], limits[:, 1], size=(20000, robot.n_joints))
    nearest = np.min([clearances(robot, theta[k:k + 2000], pairs).min(axis=0) for k in range(0, len(theta), 2000)],
                     axis=0)
    clear = status == "clear"
    assert np.all(nearest[clear] >= margin), nearest[clear].min()
    # a pair kept as reachable has a shape within the margin, found by the search itself; the
    # brute force finds most of them too (it samples the whole range, the search stops early)
    reachable = status == "reachable"
    assert np.all(found.closest[reachable] < margin)
    assert np.mean(nearest[reachable] < margin) > 0.8


def test_the_verdicts_are_memoised_on_disk(tmp_path, monkeypatch):
    monkeypatch.setenv("REORIENT_CACHE_DIR", str(tmp_path))
    robot, limits, margin = _solo12()
    reach._reachable.cache_clear()
    first = reach.reachable_pairs(robot, limits, margin)
    entries = list((tmp_path / "reach").glob("*.json"))
    assert len(entries) == 1
    reach._reachable.cache_clear()            # as a new process would
    calls = []
    monkeypatch.setattr(reach, "_run", lambda *args: calls.append(args))
    again = reach.reachable_pairs(robot, limits, margin)
    assert not calls and again.status == first.status and again.boxes == first.boxes
    np.testing.assert_array_equal(again.closest, first.closest)
    # an entry for a different pair list (a robot edited in place) is computed again
    entries[0].write_text('{"status": ["clear"], "closest": [1.0], "boxes": 1}', encoding="utf-8")
    reach._reachable.cache_clear()
    monkeypatch.undo()
    monkeypatch.setenv("REORIENT_CACHE_DIR", str(tmp_path))
    redone = reach.reachable_pairs(robot, limits, margin)
    assert redone.status == first.status
    key = cache_key(robot.key(), np.asarray(limits, float), margin, reach.DEFAULT_BUDGET,
                    float(reach.REACH_CACHE_VERSION))
    assert cache_path("reach", key, ".json") == entries[0]
    reach._reachable.cache_clear()
