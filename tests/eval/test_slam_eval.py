"""A short version of issue 4's SLAM acceptance run: 1 seed, 1 simulated minute, kinematic backend."""

from __future__ import annotations

import numpy as np
import pytest

from navgym.eval import slam_eval
from navgym.eval.metrics import chi2_band
from navgym.eval.slam_eval import evaluate_slam, run_tour, score_tour
from navgym.eval.tour import TOUR_CLEARANCE_M, tour_goal, tour_waypoints
from navgym.robot.backend import SensorFrame, Twist
from navgym.sim.kinematic import KinematicBackend
from navgym.worlds import make_world


def test_tour_waypoints_keep_clear_of_obstacles() -> None:
    for name in ("turtlebot3_world", "stage", "office", "turtlebot3_world-nopillars", "random-0-p0"):
        world = make_world(name)
        wp = tour_waypoints(name)
        legs = np.concatenate([np.linspace(a, b, 50) for a, b in zip(wp, np.roll(wp, -1, axis=0), strict=True)])
        assert world.clearance(legs).min() >= TOUR_CLEARANCE_M == 0.28  # robot radius 0.105 m + estimate error
        assert np.linalg.norm(legs - np.asarray(tour_goal(name)), axis=1).min() > 0.3  # never "reaches" the goal


def _one_minute_tour_checks(sensing: str) -> None:
    tour = run_tour(0, 1.0, backend="kinematic", close=False, sensing=sensing)
    try:
        s = score_tour(tour)
    finally:
        tour.env.close()
    assert not tour.collided and tour.steps == 300 and tour.distance_m > 8.0
    # the issue-4 inequalities that are meaningful after one minute
    assert s.ate_slam_m <= 0.05 and s.ate_slam_unaligned_m <= 0.05
    assert s.ate_odom_m >= 5.0 * s.ate_slam_m
    assert s.duplicates == 0 and s.spurious == 0 and s.landmarks_matched == s.landmarks >= 6
    assert s.landmark_rmse_m < 0.03
    # a partial map after one minute: what is mapped must be right
    assert s.map.precision_occupied >= 0.8 and s.map.precision_free >= 0.95
    lo, hi = chi2_band(3, 1)
    assert lo <= s.anees <= hi
    lo2, hi2 = chi2_band(2, 1)
    assert lo2 <= s.anis <= hi2


def test_one_minute_tour_meets_the_slam_criteria_on_the_model_the_filter_assumes() -> None:
    # sensing="ideal": the simulator draws its errors from the shapes the filter models (the thesis's case)
    _one_minute_tour_checks("ideal")


def test_one_minute_tour_meets_the_slam_criteria_under_datasheet_errors() -> None:
    """Datasheet sensing with the nominal estimator (range bias as consider parameters): the same criteria
    as the ideal tour, ANEES in its band included (an over-confident white-noise filter fails this: ANEES
    18.7 against the band's 9.35 before the consider terms)."""
    _one_minute_tour_checks("datasheet")


def test_evaluate_slam_reports_checks() -> None:
    ev = evaluate_slam([1], minutes=0.1, backend="kinematic")
    assert set(ev.checks) >= {"ate_slam<=0.05m", "ate_ratio>=5", "anees_in_band", "iou_occupied>=0.7"}
    assert ev.anees_band == chi2_band(3, 1)
    assert "| 1 |" in ev.table()
    assert not ev.checks["iou_occupied>=0.7"] or ev.scores[0].map.iou_occupied >= 0.7


class _SpyBackend(KinematicBackend):
    """The kinematic backend, counting steps and closes; its step raises from step ``fail_at_step`` on."""

    def __init__(self, fail_at_step: int | None = None) -> None:
        super().__init__(make_world("turtlebot3_world"))
        self.fail_at_step = fail_at_step
        self.steps = 0
        self.closes = 0

    def step(self, cmd: Twist, duration_s: float | None = None) -> SensorFrame:
        self.steps += 1
        if self.fail_at_step is not None and self.steps >= self.fail_at_step:
            raise RuntimeError("simulated backend failure")
        return super().step(cmd, duration_s)

    def close(self) -> None:
        self.closes += 1
        super().close()


@pytest.mark.parametrize("close", [True, False])
def test_run_tour_closes_the_env_when_a_step_fails(close: bool) -> None:
    spy = _SpyBackend(fail_at_step=4)
    with pytest.raises(RuntimeError, match="simulated backend failure"):
        run_tour(0, 1.0, backend=spy, close=close)
    assert spy.steps == 4 and spy.closes >= 1  # even with close=False: nobody else holds the env


@pytest.mark.parametrize("fail_in", ["step", "score"])
def test_evaluate_slam_closes_env_and_progress_bar_on_error(fail_in: str, monkeypatch: pytest.MonkeyPatch) -> None:
    import tqdm

    bars: list[tqdm.tqdm] = []
    closed: list[tqdm.tqdm] = []

    class SpyBar(tqdm.tqdm):
        def __init__(self, *args: object, **kwargs: object) -> None:
            super().__init__(*args, **kwargs)
            bars.append(self)

        def close(self) -> None:
            closed.append(self)
            super().close()

    monkeypatch.setattr(tqdm, "tqdm", SpyBar)
    spy = _SpyBackend(fail_at_step=3 if fail_in == "step" else None)
    if fail_in == "score":

        def failing_score(tour: object) -> None:
            raise RuntimeError("simulated scoring failure")

        monkeypatch.setattr(slam_eval, "score_tour", failing_score)
    with pytest.raises(RuntimeError, match=f"simulated {'backend' if fail_in == 'step' else 'scoring'} failure"):
        evaluate_slam([0, 1], minutes=0.1, backend=spy, progress=True)
    assert spy.closes >= 1
    assert len(bars) == 1 and bars[0] in closed
