"""The pose graph behind scan SLAM's loop closures: Jacobians, exact recovery, a dense least-squares oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import least_squares

from navgym.geometry import se2_compose, se2_inverse, wrap_angle
from navgym.slam.pose_graph import PoseGraph, edge_error, edge_jacobians


def _square_loop(n_side: int = 6, side_m: float = 3.0) -> np.ndarray:
    """True poses around a square, turning 90 degrees at each corner (4 n_side poses)."""
    poses, p = [], np.zeros(3)
    step = np.array([side_m / n_side, 0.0, 0.0])
    for _corner in range(4):
        for _ in range(n_side):
            poses.append(p.copy())
            p = se2_compose(p, step)
        p = se2_compose(p, np.array([0.0, 0.0, math.pi / 2]))
    return np.array(poses)


def _rel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    z = se2_compose(se2_inverse(a), b)
    z[2] = wrap_angle(z[2])
    return z


def _graph(true: np.ndarray, odo_z: list[np.ndarray], info: np.ndarray, huber_k: float = 3.0) -> PoseGraph:
    g = PoseGraph(huber_k=huber_k)
    p = true[0].copy()
    g.add_node(p)
    for k, z in enumerate(odo_z, start=1):
        p = se2_compose(p, z)
        g.add_node(p)
        g.add_edge(k - 1, k, z, info)
    return g


def test_jacobians_match_finite_differences() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        xi, xj, z = rng.normal(0, 1, 3), rng.normal(0, 1, 3), rng.normal(0, 1, 3)
        a, b = edge_jacobians(xi, xj, z)
        h = 1e-6
        for c in range(3):
            d = np.zeros(3)
            d[c] = h
            num_a = (edge_error(xi + d, xj, z) - edge_error(xi - d, xj, z)) / (2 * h)
            num_b = (edge_error(xi, xj + d, z) - edge_error(xi, xj - d, z)) / (2 * h)
            num_a[2], num_b[2] = wrap_angle(num_a[2] * 2 * h) / (2 * h), wrap_angle(num_b[2] * 2 * h) / (2 * h)
            np.testing.assert_allclose(a[:, c], num_a, atol=1e-6)
            np.testing.assert_allclose(b[:, c], num_b, atol=1e-6)


def test_error_is_zero_at_the_true_relative_pose() -> None:
    xi, xj = np.array([1.0, -2.0, 0.7]), np.array([3.0, 0.5, -2.9])
    np.testing.assert_allclose(edge_error(xi, xj, _rel(xi, xj)), 0.0, atol=1e-12)


def test_a_loop_with_exact_edges_recovers_the_true_poses_from_a_bent_start() -> None:
    true = _square_loop()
    n = len(true)
    info = np.diag([100.0, 100.0, 400.0])
    # odometry that over-reads every turn by 10 %: the chain alone ends far from the start
    odo = []
    for k in range(1, n):
        z = _rel(true[k - 1], true[k])
        odo.append(z * np.array([1.0, 1.0, 1.1]))
    g = _graph(true, odo, info)
    drift = np.hypot(*(np.asarray(g.poses)[-1, :2] - true[-1, :2]))
    assert drift > 0.5  # the chain drifts
    # now the truth: replace every odometry edge by the true increment and close the loop exactly
    g.edges = []
    for k in range(1, n):
        g.add_edge(k - 1, k, _rel(true[k - 1], true[k]), info)
    g.add_edge(n - 1, 0, _rel(true[n - 1], true[0]), info, kind="loop")
    iters = g.optimize(max_iterations=50)
    est = np.asarray(g.poses)
    np.testing.assert_allclose(est[:, :2], true[:, :2], atol=1e-7)
    np.testing.assert_allclose(wrap_angle(est[:, 2] - true[:, 2]), 0.0, atol=1e-7)
    assert 1 <= iters < 50
    assert g.cost() < 1e-12


def test_biased_loop_matches_a_dense_least_squares_oracle() -> None:
    """Same cost (quadratic: no edge beyond the Huber threshold), solved by scipy's least_squares."""
    true = _square_loop()
    n = len(true)
    info_odo = np.diag([25.0, 25.0, 100.0])
    info_loop = np.diag([1e4, 1e4, 4e4])
    odo = [_rel(true[k - 1], true[k]) * np.array([1.0, 1.0, 1.02]) for k in range(1, n)]
    g = _graph(true, odo, info_odo, huber_k=1e6)  # Huber never active: plain least squares
    g.add_edge(n - 1, 0, _rel(true[n - 1], true[0]), info_loop, kind="loop")
    x0 = np.asarray(g.poses).copy()
    g.optimize(max_iterations=100)
    est = np.asarray(g.poses)
    chol = {id(e): np.linalg.cholesky(e.info).T for e in g.edges}

    def res(v: np.ndarray) -> np.ndarray:
        x = np.vstack([x0[:1], v.reshape(-1, 3)])
        return np.concatenate([chol[id(e)] @ edge_error(x[e.i], x[e.j], e.z) for e in g.edges])

    sol = least_squares(res, x0[1:].ravel(), xtol=1e-14, ftol=1e-14, gtol=1e-14)
    oracle = np.vstack([x0[:1], sol.x.reshape(-1, 3)])
    np.testing.assert_allclose(est[:, :2], oracle[:, :2], atol=1e-6)
    np.testing.assert_allclose(wrap_angle(est[:, 2] - oracle[:, 2]), 0.0, atol=1e-6)
    # and the loop closure pulled the end back: much closer to the truth than the chain
    assert np.hypot(*(est[-1, :2] - true[-1, :2])) < 0.2 * np.hypot(*(x0[-1, :2] - true[-1, :2]))


def test_huber_bounds_a_wrong_closure() -> None:
    """Three right closures and one 2 m off: under Huber the graph stays near the truth, as a plain quadratic
    it bends towards the wrong one."""
    true = _square_loop()
    n = len(true)
    info = np.diag([1e4, 1e4, 4e4])
    odo = [_rel(true[k - 1], true[k]) for k in range(1, n)]
    err = {}
    for k in (3.0, 1e6):
        g = _graph(true, odo, info, huber_k=k)
        for i, j in ((0, n - 1), (2, n - 3), (n // 4, 3 * n // 4)):
            g.add_edge(i, j, _rel(true[i], true[j]), info, kind="loop")
        g.add_edge(n // 2, 1, _rel(true[n // 2], true[1]) + np.array([2.0, 0.0, 0.0]), info, kind="loop")
        g.optimize(max_iterations=100)
        err[k] = float(np.max(np.hypot(*(np.asarray(g.poses)[:, :2] - true[:, :2]).T)))
    assert err[3.0] < 0.5 * err[1e6]
    assert err[1e6] > 0.2  # the quadratic really bends


def test_huber_cost_is_the_formula() -> None:
    g = PoseGraph(huber_k=2.0)
    g.add_node(np.zeros(3))
    g.add_node(np.array([1.0, 0.0, 0.0]))
    g.add_edge(0, 1, np.array([0.9, 0.0, 0.0]), np.eye(3) * 100.0)  # r = 0.1 * 10 = 1: quadratic
    assert g.cost() == pytest.approx(1.0)
    g.edges = []
    g.add_edge(0, 1, np.array([0.5, 0.0, 0.0]), np.eye(3) * 100.0)  # r = 5 > k: 2 k r - k^2
    assert g.cost() == pytest.approx(2 * 2.0 * 5.0 - 4.0)
    np.testing.assert_allclose(g.residuals(), [5.0])


def test_inputs_fail_closed() -> None:
    g = PoseGraph()
    g.add_node(np.zeros(3))
    g.add_node(np.ones(3))
    with pytest.raises(ValueError, match="two different existing nodes"):
        g.add_edge(0, 2, np.zeros(3), np.eye(3))
    with pytest.raises(ValueError, match="positive definite"):
        g.add_edge(0, 1, np.zeros(3), -np.eye(3))
    with pytest.raises(ValueError, match="finite"):
        g.add_node(np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="huber_k"):
        PoseGraph(huber_k=0.0)
    with pytest.raises(ValueError, match="kind"):
        g.add_edge(0, 1, np.zeros(3), np.eye(3), kind="gps")


def test_edge_arrays_match_the_per_edge_formulas() -> None:
    """The vectorised errors and Jacobians (what optimize uses) equal edge_error / edge_jacobians edge by edge,
    headings near +-pi included (the wrap)."""
    from navgym.slam.pose_graph import edge_arrays, edge_error, edge_jacobians

    rng = np.random.default_rng(7)
    x = np.column_stack([rng.uniform(-5, 5, (40, 2)), rng.uniform(-np.pi, np.pi, 40)])
    x[:5, 2] = np.pi - 1e-3
    i = rng.integers(0, 40, 200)
    j = (i + rng.integers(1, 40, 200)) % 40
    z = np.column_stack([rng.normal(0, 2, (200, 2)), rng.uniform(-np.pi, np.pi, 200)])
    e, a, b = edge_arrays(x, i, j, z)
    for k in range(200):
        np.testing.assert_allclose(e[k], edge_error(x[i[k]], x[j[k]], z[k]), atol=1e-12)
        a_k, b_k = edge_jacobians(x[i[k]], x[j[k]], z[k])
        np.testing.assert_allclose(a[k], a_k, atol=1e-12)
        np.testing.assert_allclose(b[k], b_k, atol=1e-12)
