"""A short version of issue 4's SLAM acceptance run: 1 seed, 1 simulated minute, kinematic backend."""

from __future__ import annotations

import numpy as np

from navgym.eval.metrics import chi2_band
from navgym.eval.slam_eval import evaluate_slam, run_tour, score_tour
from navgym.eval.tour import TOUR_GOALS, tour_waypoints
from navgym.sim.worlds import make_world


def test_tour_waypoints_keep_clear_of_obstacles() -> None:
    for name in ("turtlebot3_world", "stage"):
        world = make_world(name)
        wp = tour_waypoints(name)
        legs = np.concatenate([np.linspace(a, b, 50) for a, b in zip(wp, np.roll(wp, -1, axis=0), strict=True)])
        assert world.clearance(legs).min() > 0.28  # robot radius 0.105 m + margin for estimate error
        assert np.linalg.norm(legs - np.asarray(TOUR_GOALS[name]), axis=1).min() > 0.3  # never "reaches" the goal


def test_one_minute_tour_meets_the_slam_criteria() -> None:
    tour = run_tour(0, 1.0, backend="kinematic", close=False)
    try:
        s = score_tour(tour)
    finally:
        tour.env.close()
    assert not tour.collided and tour.steps == 300 and tour.distance_m > 8.0
    # the issue-4 inequalities that are meaningful after one minute
    assert s.ate_slam_m <= 0.05 and s.ate_slam_unaligned_m <= 0.05
    assert s.ate_odom_m >= 5.0 * s.ate_slam_m
    lo, hi = chi2_band(3, 1)
    assert lo <= s.anees <= hi
    lo2, hi2 = chi2_band(2, 1)
    assert lo2 <= s.anis <= hi2
    assert s.duplicates == 0 and s.spurious == 0 and s.landmarks_matched == s.landmarks >= 6
    assert s.landmark_rmse_m < 0.03
    # a partial map after one minute: what is mapped must be right
    assert s.map.precision_occupied >= 0.8 and s.map.precision_free >= 0.95


def test_evaluate_slam_reports_checks() -> None:
    ev = evaluate_slam([1], minutes=0.1, backend="kinematic")
    assert set(ev.checks) >= {"ate_slam<=0.05m", "ate_ratio>=5", "anees_in_band", "iou_occupied>=0.7"}
    assert ev.anees_band == chi2_band(3, 1)
    assert "| 1 |" in ev.table()
    assert not ev.checks["iou_occupied>=0.7"] or ev.scores[0].map.iou_occupied >= 0.7
