"""The NLP's constraints evaluated at a *known exact* trajectory (no IPOPT).

The trajectory: joint accelerations piecewise constant on ``COARSE`` equal pieces of
``[0, T]`` (seeded), joint angles and rates their exact integrals (quadratic / linear per
piece), and the attitude of link 1 from the independent simulator (DOP853, rtol 1e-12,
restarted at the pieces' ends). Every mesh used below refines the pieces (``N`` is a multiple
of ``COARSE``), so the trajectory is the *same* for every ``N`` and the control is exactly
constant per interval.

What the transcriptions must do with it:

* joint rows of the defects and of the continuity equations vanish (to rounding): the joint
  dynamics are polynomial of degree <= 2, which every scheme integrates exactly;
* attitude defects are the local truncation error of the scheme. Collocation of degree ``d``
  (Radau or Legendre): the rows are ``h (p'(t_i) - x'(t_i))`` with ``p`` the degree-``d``
  interpolant of the exact solution through ``[x0, stages]``; ``p' - x' = O(h^d)`` at the
  nodes, so the defect is ``O(h^(d+1))`` -- order 4 for degree 3 (the superconvergent order
  ``2d - 1`` / ``2d`` is that of the *solution* at mesh points, not of this residual).
  Trapezoidal: ``x1 - x0 - h/2 (f0 + f1) = -h^3/12 x''' + ...``: order 3;
* the terminal rows are the vector part of ``conj(q_target) (x) q(T)``;
* the range rows are >= 0 exactly when each interval's quadratic stays inside the range.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

import ocp
from ocp.transcription.nlp import RANGE_MARGIN, Layout, build_nlp
from ocp.problem import ReorientationProblem
from ocp.problem.limits import Limits
from ocp.model.rotations import attitude_error_deg, quat_conjugate, quat_multiply
from ocp.check.simulate import JointMotion, simulate
from ocp.solver.solve import NLPSolution, sample_solution
from ocp.transcription import make_transcription

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
T_EXACT = 1.2           # s
COARSE = 4              # pieces of the exact acceleration profile
ACC = 15.0              # rad/s^2, bound of the seeded piecewise-constant accelerations
JOINT_TOL = 1e-10       # joint rows (scaled) of defects and continuity
# (scheme, degree) -> expected order of the max attitude defect when N doubles
SCHEMES = {("radau", 3): 4, ("legendre", 3): 4, ("radau", 2): 3, ("trapezoidal", 3): 3}
MESHES = (8, 16, 32, 64)


# --- the exact trajectory -------------------------------------------------------------------

class Exact:
    """Piecewise-constant accelerations ``acc`` (j, M) on ``M`` equal pieces of ``[0, T]``."""

    def __init__(self, robot: ocp.Robot, acc: np.ndarray, duration: float, theta0: np.ndarray | None = None):
        self.robot, self.acc, self.T = robot, np.asarray(acc, float), float(duration)
        j, m = self.acc.shape
        self.H = self.T / m
        th = [np.zeros(j) if theta0 is None else np.asarray(theta0, float)]
        dth = [np.zeros(j)]
        for k in range(m):
            th.append(th[-1] + dth[-1] * self.H + 0.5 * self.acc[:, k] * self.H ** 2)
            dth.append(dth[-1] + self.acc[:, k] * self.H)
        self.th, self.dth = np.array(th), np.array(dth)   # (M + 1, j) at the pieces' ends

    def piece(self, t: np.ndarray) -> np.ndarray:
        return np.clip(np.floor(np.asarray(t, float) / self.H).astype(int), 0, self.acc.shape[1] - 1)

    def joints(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``theta, dtheta, ddtheta`` at ``t (M,)``, each (M, j)."""
        t = np.atleast_1d(np.asarray(t, float))
        m = self.piece(t)
        s = (t - m * self.H)[:, None]
        a = self.acc[:, m].T
        return self.th[m] + self.dth[m] * s + 0.5 * a * s ** 2, self.dth[m] + a * s, a

    def attitude(self, t: np.ndarray) -> np.ndarray:
        """Quaternions (M, 4) at sorted times ``t`` from the independent simulator."""
        motion = JointMotion(0.0, self.T, lambda s: tuple(v[0] for v in self.joints(s)[:2]),
                             knots=np.arange(self.acc.shape[1] + 1) * self.H)
        return simulate(self.robot, motion, IDENTITY, t_eval=t, rtol=1e-12, atol=1e-13).quaternion

    def decision_vector(self, nlp) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``w`` of this trajectory on ``nlp``'s mesh, with the physical arrays it packs."""
        layout, tr = nlp.layout, nlp.transcription
        n, ns = layout.n_intervals, tr.n_stage
        assert n % self.acc.shape[1] == 0, "the mesh must refine the acceleration pieces"
        h = self.T / n
        t_mesh = np.arange(n + 1) * h
        t_stage = (np.arange(n)[None, :] + tr.tau[:, None]) * h           # (ns, N)
        times = np.unique(np.concatenate([t_mesh, t_stage.ravel()]))
        quat = dict(zip(times.tolist(), self.attitude(times)))

        def state(t: np.ndarray) -> np.ndarray:
            th, dth, _ = self.joints(t)
            q = np.array([quat[v] for v in t.tolist()])
            return np.column_stack([q, th, dth]).T                       # (nx, len(t))

        states = state(t_mesh)
        stages = np.stack([state(t_stage[i]) for i in range(ns)], axis=1)  # (nx, ns, N)
        controls = self.joints((np.arange(n) + 0.5) * h)[2].T              # (nu, N)
        return layout.pack(self.T, states, stages, controls), states, stages, controls, t_mesh


def seeded_exact(robot: ocp.Robot, seed: int) -> Exact:
    rng = np.random.default_rng(seed)
    return Exact(robot, rng.uniform(-ACC, ACC, size=(robot.n_joints, COARSE)), T_EXACT)


def make_problem(robot: ocp.Robot, target=None, limits: Limits | None = None) -> ReorientationProblem:
    target = [math.cos(0.6), 0.48 * math.sin(0.6), -0.6 * math.sin(0.6), 0.64 * math.sin(0.6)] \
        if target is None else target
    return ReorientationProblem(robot=robot, initial_quaternion=IDENTITY, target_quaternion=target,
                                joint_start=np.zeros(robot.n_joints),
                                limits=Limits.from_robot(robot) if limits is None else limits,
                                duration=(0.1, 60.0))


def eval_g(nlp, w: np.ndarray) -> np.ndarray:
    return np.asarray(ca.Function("g", [nlp.nlp["x"]], [nlp.nlp["g"]])(w)).ravel()


def split_g(nlp, g: np.ndarray) -> dict[str, np.ndarray]:
    """``g`` -> defects (nx, ns, N), continuity (nx, N), terminal (3,), ranges (rows, N)."""
    n, ns, nx = nlp.layout.n_intervals, nlp.layout.n_stage, nlp.layout.nx
    i = nx * ns * n
    out = {"defects": g[:i].reshape(nx, ns, n, order="F"),
           "continuity": g[i:i + nx * n].reshape(nx, n, order="F"),
           "terminal": g[i + nx * n:i + nx * n + 3]}
    rest = g[i + nx * n + 3:]
    assert rest.size % n == 0
    out["ranges"] = rest.reshape(-1, n, order="F")
    return out


@pytest.fixture(scope="module", params=["planar3", "spatial4"])
def robot(request) -> ocp.Robot:
    return ocp.load_robot(request.param)


# --- Layout ---------------------------------------------------------------------------------

@pytest.mark.parametrize("free_time", [True, False])
def test_layout_pack_unpack_roundtrip_is_exact_and_follows_the_documented_order(free_time):
    n, ns, nx, nu = 5, 3, 8, 2
    # power-of-two scales: division and multiplication are exact, so the round trip must be too
    sx = 2.0 ** np.arange(-3, nx - 3)
    su = np.array([0.25, 64.0])
    layout = Layout(n, ns, nx, nu, free_time, sx, su)
    rng = np.random.default_rng(7)
    states, stages, controls = rng.normal(size=(nx, n + 1)), rng.normal(size=(nx, ns, n)), rng.normal(size=(nu, n))
    w = layout.pack(2.5, states, stages, controls)
    assert w.shape == (layout.size,) == (int(free_time) + nx * (n + 1) + nx * ns * n + nu * n,)
    duration, s2, c2, u2 = layout.unpack(w, None if free_time else 2.5)
    assert duration == 2.5
    assert np.array_equal(s2, states) and np.array_equal(c2, stages) and np.array_equal(u2, controls)
    # the documented layout: [T], vec(Zs), vec(Zc) (column k = stages of interval k), vec(Zu)
    i0 = int(free_time)
    if free_time:
        assert w[0] == 2.5
    for k in range(n + 1):
        assert np.array_equal(w[i0 + nx * k:i0 + nx * (k + 1)], states[:, k] / sx)
    i1 = i0 + nx * (n + 1)
    for k in range(n):
        for s in range(ns):
            start = i1 + nx * ns * k + nx * s
            assert np.array_equal(w[start:start + nx], stages[:, s, k] / sx)
    i2 = i1 + nx * ns * n
    assert np.array_equal(w[i2:].reshape(nu, n, order="F"), controls / su[:, None])
    # the symbolic split sees the same blocks
    _, zs, zc, zu = layout.split(ca.DM(w))
    assert np.array_equal(np.asarray(zs), states / sx[:, None])
    assert np.array_equal(np.asarray(zu), controls / su[:, None])
    assert np.array_equal(np.asarray(zc)[nx:2 * nx, 3], stages[:, 1, 3] / sx)


def test_layout_roundtrip_on_a_built_nlp(robot):
    nlp = build_nlp(make_problem(robot), make_transcription("radau", 3), 8)
    layout = nlp.layout
    rng = np.random.default_rng(3)
    nx, ns, n, nu = layout.nx, layout.n_stage, layout.n_intervals, layout.nu
    states, stages, controls = rng.normal(size=(nx, n + 1)), rng.normal(size=(nx, ns, n)), rng.normal(size=(nu, n))
    w = layout.pack(1.75, states, stages, controls)
    duration, s2, c2, u2 = layout.unpack(w)
    assert duration == 1.75
    for a, b in ((s2, states), (c2, stages), (u2, controls)):
        np.testing.assert_allclose(a, b, rtol=4e-16, atol=0)     # x / s * s: at most one ulp
    np.testing.assert_allclose(layout.pack(*layout.unpack(w)), w, rtol=4e-16, atol=0)
    assert nlp.lbx.shape == nlp.ubx.shape == w.shape


# --- defects and continuity at the exact trajectory -----------------------------------------

@pytest.mark.parametrize("scheme,degree", list(SCHEMES))
def test_joint_rows_vanish_and_attitude_defects_shrink_at_the_scheme_order(robot, scheme, degree):
    exact = seeded_exact(robot, seed=11)
    transcription = make_transcription(scheme, degree)
    problem = make_problem(robot)
    expected = SCHEMES[(scheme, degree)]
    defect_max, continuity_max = [], []
    for n in MESHES:
        nlp = build_nlp(problem, transcription, n)
        w, *_ = exact.decision_vector(nlp)
        parts = split_g(nlp, eval_g(nlp, w))
        dfc, cont = parts["defects"], parts["continuity"]
        assert np.max(np.abs(dfc[4:])) <= JOINT_TOL, f"{scheme} N={n}: joint defects {np.max(np.abs(dfc[4:])):.2e}"
        assert np.max(np.abs(cont[4:])) <= JOINT_TOL, f"{scheme} N={n}: joint continuity {np.max(np.abs(cont[4:])):.2e}"
        if scheme in ("radau", "trapezoidal"):
            # the end state *is* the last stage state, taken at the same time as the next mesh point
            assert np.max(np.abs(cont[:4])) == 0.0
        defect_max.append(np.max(np.abs(dfc[:4])))
        continuity_max.append(np.max(np.abs(cont[:4])))
    defect_max = np.array(defect_max)
    orders = np.log2(defect_max[:-1] / defect_max[1:])
    msg = f"{robot.name} {scheme}{degree}: max attitude defects {defect_max} orders {np.round(orders, 2)}"
    print(msg)
    assert np.all(defect_max > 0), msg
    # the order approaches ``expected`` from below on these meshes (3.6 -> 3.9 for degree 3)
    assert np.all(orders[1:] >= expected - 0.45), msg
    assert expected - 0.2 <= orders[-1] <= expected + 0.5, msg
    if scheme == "legendre":  # extrapolated end state: the continuity rows carry an O(h^4) error
        c = np.array(continuity_max)
        c_orders = np.log2(c[:-1] / c[1:])
        assert expected - 0.2 <= c_orders[-1] <= expected + 0.5, f"continuity {c} orders {c_orders}"


def test_terminal_rows_are_the_vector_part_of_the_attitude_error(robot):
    exact = seeded_exact(robot, seed=5)
    rng = np.random.default_rng(9)
    for target in (rng.normal(size=4), np.array([0.0, 0.0, 0.0, 1.0]), -IDENTITY):
        target = target / np.linalg.norm(target)
        problem = make_problem(robot, target=target)
        nlp = build_nlp(problem, make_transcription("radau", 3), 8)
        w, states, *_ = exact.decision_vector(nlp)
        terminal = split_g(nlp, eval_g(nlp, w))["terminal"]
        q_end = states[0:4, -1]
        expected = quat_multiply(quat_conjugate(target), q_end)[1:]
        np.testing.assert_allclose(terminal, expected, rtol=0, atol=1e-15)
        # and the rows vanish when the target is where the trajectory ends (either sign)
        for sign in (1.0, -1.0):
            nlp_hit = build_nlp(make_problem(robot, target=sign * q_end), make_transcription("radau", 3), 8)
            assert np.max(np.abs(split_g(nlp_hit, eval_g(nlp_hit, w))["terminal"])) <= 1e-15


# --- range rows -----------------------------------------------------------------------------

def _interval_extremes(exact: Exact, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact max and min (N, j) of each joint's quadratic on each of ``n`` intervals."""
    h = exact.T / n
    t0 = np.arange(n) * h
    th0, v0, _ = exact.joints(t0)
    a = exact.joints(t0 + 0.5 * h)[2]
    th1 = exact.joints(t0 + h)[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(a != 0, -v0 / a, -1.0)
    inside = (s > 0) & (s < h)
    vertex = np.where(inside, th0 + v0 * s + 0.5 * a * s ** 2, th0)
    return np.maximum.reduce([th0, th1, vertex]), np.minimum.reduce([th0, th1, vertex])


def test_range_rows_are_nonnegative_exactly_when_the_interval_stays_inside():
    robot = ocp.load_robot("planar3")
    # pieces [a, -2a, a]: rest to rest, joint 1 peaks at 1.5 pieces -- between mesh points when
    # each piece holds an odd number of intervals; joint 2 dips the same way (lower bound)
    a = np.array([20.0, -12.0])
    exact = Exact(robot, np.outer(a, [1.0, -2.0, 1.0]), 0.9)
    n = 9
    t_mesh = np.linspace(0.0, exact.T, n + 1)
    th_mesh = exact.joints(t_mesh)[0]
    th_max, th_min = _interval_extremes(exact, n)
    peak1, dip2 = th_max[:, 0].max(), th_min[:, 1].min()
    assert peak1 > th_mesh[:, 0].max() + 1e-3 and dip2 < th_mesh[:, 1].min() - 1e-3

    def rows(position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        limits = Limits.from_robot(robot).with_position(position)
        nlp = build_nlp(make_problem(robot, target=[0.0, 0.0, 0.0, 1.0], limits=limits),
                        make_transcription("radau", 3), n)
        w, *_ = exact.decision_vector(nlp)
        g = eval_g(nlp, w)
        n_eq = int(np.sum(nlp.lbg == nlp.ubg))
        assert np.all(nlp.lbg[n_eq:] == 0) and np.all(np.isinf(nlp.ubg[n_eq:]))
        return split_g(nlp, g)["ranges"], _tightened(position)

    # inside with room: every row > 0
    wide = np.array([[th_min[:, 0].min() - 0.2, peak1 + 0.2], [dip2 - 0.2, th_max[:, 1].max() + 0.2]])
    ranges, _ = rows(wide)
    assert ranges.shape == (4, n)       # per interval: joint 1 hi, lo; joint 2 hi, lo
    assert np.all(ranges > 0)

    # hi of joint 1 and lo of joint 2 between the mesh points' extreme and the true extreme
    tight = wide.copy()
    tight[0, 1] = 0.5 * (th_mesh[:, 0].max() + peak1)
    tight[1, 0] = 0.5 * (th_mesh[:, 1].min() + dip2)
    ranges, lim = rows(tight)
    assert np.all(lim[0, 1] > th_mesh[:, 0]) and np.all(lim[1, 0] < th_mesh[:, 1])  # mesh points inside
    over = np.column_stack([th_max[:, 0] > lim[0, 1], th_min[:, 0] < lim[0, 0],
                            th_max[:, 1] > lim[1, 1], th_min[:, 1] < lim[1, 0]]).T   # (4, N)
    assert over[0].any() and over[3].any() and not over[1].any() and not over[2].any()
    assert np.all(ranges[over] < 0), ranges
    assert np.all(ranges[~over] >= 0), ranges
    # quantitatively: when the middle Bezier point is outside, row / (p0 - 2 pm + p1) is the
    # interval's minimum distance to the limit (the quadratic's vertex value)
    h = exact.T / n
    th0, v0, _ = exact.joints(np.arange(n) * h)
    p0, p1 = lim[0, 1] - th_mesh[:-1, 0], lim[0, 1] - th_mesh[1:, 0]
    pm = lim[0, 1] - (th0[:, 0] + 0.5 * h * v0[:, 0])
    sel = pm < 0
    assert sel.any()
    np.testing.assert_allclose(ranges[0, sel] / (p0 - 2 * pm + p1)[sel], (lim[0, 1] - th_max[:, 0])[sel],
                               rtol=1e-9, atol=1e-13)


def _tightened(position: np.ndarray) -> np.ndarray:
    width = position[:, 1] - position[:, 0]
    return np.column_stack([position[:, 0] + RANGE_MARGIN * width, position[:, 1] - RANGE_MARGIN * width])


# --- sample_solution ------------------------------------------------------------------------

@pytest.mark.parametrize("scheme", ["radau", "legendre", "trapezoidal"])
def test_sample_solution_reproduces_the_exact_joint_motion(robot, scheme):
    exact = seeded_exact(robot, seed=21)
    rng = np.random.default_rng(4)
    times = np.sort(np.concatenate([rng.uniform(0.0, exact.T, 200), [0.0, exact.T]]))
    th, dth, ddth = exact.joints(times)
    q_sim = exact.attitude(times)
    inner = (times > 0) & (times < exact.T)   # accelerations jump at mesh points; none are sampled inside
    errors = []
    for n in (32, 64):
        nlp = build_nlp(make_problem(robot), make_transcription(scheme, 3), n)
        w, *_ = exact.decision_vector(nlp)
        solution = NLPSolution(nlp=nlp, w=w, success=True, status="x", iterations=0, solve_time_s=0.0, stats={})
        quat, theta, dtheta, ddtheta = sample_solution(solution, times)
        np.testing.assert_allclose(theta, th, rtol=0, atol=1e-12)
        np.testing.assert_allclose(dtheta, dth, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ddtheta[inner], ddth[inner], rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, rtol=0, atol=1e-14)
        errors.append(float(np.max(attitude_error_deg(quat, q_sim))))
    # the attitude is the scheme's interpolant through exact values: degree-3 polynomial,
    # O(h^4); trapezoidal's quadratic with end slopes, O(h^3)
    order = math.log2(errors[0] / errors[1])
    expected = 3 if scheme == "trapezoidal" else 4
    print(f"{robot.name} {scheme}: attitude interpolation error {errors} deg, order {order:.2f}")
    assert order >= expected - 0.3, (errors, order)
    assert errors[1] <= (1e-4 if expected == 4 else 1e-2)
