"""The SLAM stress matrix: its NEES statistics against simulated processes with known answers, the tours of
the new worlds, the targets' thresholds, the CSV round trip, and a short run end to end."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from navgym.eval.metrics import chi2_band
from navgym.eval.stress import (
    StressCase,
    StressRun,
    integrated_autocorr_time,
    matrix_cases,
    nees_run_stats,
    run_matrix,
)
from navgym.eval.stress_report import check_targets, markdown_table, read_csv, write_csv
from navgym.eval.tour import TOUR_CLEARANCE_M, tour_goal, tour_waypoints
from navgym.worlds import make_world
from navgym.worlds.catalog import check_reachable


def _ar1(rng: np.random.Generator, phi: float, n: int, size: int = 1) -> np.ndarray:
    """(size, n) unit-variance AR(1) series: x_t = phi x_{t-1} + sqrt(1 - phi^2) e_t, started stationary."""
    x = np.empty((size, n))
    x[:, 0] = rng.standard_normal(size)
    e = rng.standard_normal((size, n)) * math.sqrt(1.0 - phi**2)
    for t in range(1, n):
        x[:, t] = phi * x[:, t - 1] + e[:, t]
    return x


@pytest.mark.parametrize("phi", [0.0, 0.5, 0.9])
def test_autocorrelation_time_of_an_ar1_process(phi: float) -> None:
    # AR(1): rho_k = phi^k, so tau = 1 + 2 sum phi^k = (1 + phi) / (1 - phi)
    x = _ar1(np.random.default_rng(1), phi, 200_000)[0]
    assert integrated_autocorr_time(x) == pytest.approx((1 + phi) / (1 - phi), rel=0.08)


def test_autocorrelation_time_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="finite"):
        integrated_autocorr_time(np.array([1.0, np.nan, 2.0]))
    assert integrated_autocorr_time(np.full(10, 3.0)) == 1.0


def test_run_band_covers_correlated_nees_where_the_iid_band_does_not() -> None:
    # a consistent filter's NEES: sum of squares of 3 unit-variance errors that drift (AR(1), phi = 0.95):
    # chi2(3) at every step, strongly autocorrelated; the run mean's band must hold ~95 % of the runs
    rng = np.random.default_rng(7)
    runs, n = 300, 1500
    e = _ar1(rng, 0.95, n, size=3 * runs).reshape(runs, 3, n)
    nees = np.sum(e**2, axis=1)
    stats = [nees_run_stats(v) for v in nees]
    coverage = np.mean([s["in_band"] for s in stats])
    assert 0.88 <= coverage <= 0.99
    lo, hi = chi2_band(3, n)  # treating the n steps as independent
    naive = np.mean((nees.mean(axis=1) >= lo) & (nees.mean(axis=1) <= hi))
    assert naive < 0.6
    # the per-step band holds 95 % of the steps whatever the correlation
    assert np.mean([s["in_step_band"] for s in stats]) == pytest.approx(0.95, abs=0.01)
    assert np.mean([s["ratio"] for s in stats]) == pytest.approx(1.0, abs=0.03)


def test_run_band_rejects_an_overconfident_filter() -> None:
    rng = np.random.default_rng(3)
    e = _ar1(rng, 0.9, 1500, size=3)
    s = nees_run_stats(np.sum((2.0 * e) ** 2, axis=0))  # errors twice what the covariance says: NEES x4
    assert not s["in_band"] and s["ratio"] > 2.5
    assert math.isnan(nees_run_stats(np.array([np.nan, 1.0]))["mean"])


@pytest.mark.parametrize(
    "name", ["turtlebot3_world", "turtlebot3_world-nopillars", "office", "random-0-p0", "random-5-p0", "random-2"]
)
def test_tours_keep_clear_of_obstacles_and_goal(name: str) -> None:
    world = make_world(name)
    wp = tour_waypoints(name)
    legs = np.concatenate([np.linspace(a, b, 60) for a, b in zip(wp, np.roll(wp, -1, axis=0), strict=True)])
    assert world.clearance(legs).min() >= TOUR_CLEARANCE_M
    goal = np.asarray(tour_goal(name, world))
    assert np.linalg.norm(legs - goal, axis=1).min() > 0.3  # the tour never "reaches" the env's goal
    check_reachable(world, np.asarray(world.default_start), goal, tolerance_m=0.2)  # NavEnv accepts it
    assert np.linalg.norm(wp - np.asarray(world.default_start[:2]), axis=1).min() < 0.4


def test_generated_tour_covers_the_reachable_room() -> None:
    world = make_world("random-0-p0")
    wp = tour_waypoints("random-0-p0")
    legs = np.concatenate([np.linspace(a, b, 60) for a, b in zip(wp, np.roll(wp, -1, axis=0), strict=True)])
    occ, origin = world.raster(0.1)
    rr, cc = np.nonzero(~occ)
    free = np.column_stack([origin[0] + (cc + 0.5) * 0.1, origin[1] + (rr + 0.5) * 0.1])
    free = free[world.clearance(free) > 0.5]  # the open floor (every lattice cell there is reachable here)
    d = np.min(np.linalg.norm(free[:, None, :] - legs[None, ::5, :], axis=2), axis=1)
    assert np.mean(d < 0.8) > 0.95


def test_unknown_tour_world_is_rejected_before_any_run() -> None:
    with pytest.raises(ValueError, match="no scripted tour"):
        tour_waypoints("stage-nowhere")
    with pytest.raises(ValueError, match="no scripted tour"):
        matrix_cases([0], worlds=["nowhere"])
    with pytest.raises(ValueError, match="sensing must be one of"):
        StressCase("kinematic", "office", "perfect", 0)
    with pytest.raises(ValueError, match="backend must be one of"):
        StressCase("gazebo", "office", "ideal", 0)


def test_matrix_has_every_combination_in_backend_order() -> None:
    cases = matrix_cases(range(5), backends=("kinematic", "pybullet"), minutes=1.0, slam={"scan_match": True})
    assert len(cases) == 2 * 3 * 4 * 5
    assert len(set(cases)) == len(cases)
    assert all(c.backend == "kinematic" for c in cases[:60]) and all(c.slam == (("scan_match", True),) for c in cases)


def _run(**kw: object) -> StressRun:
    base = dict(
        backend="pybullet", world="turtlebot3_world", sensing="datasheet", seed=0, minutes=5.0, noise_model="nominal",
        scan_match="off", steps=1500, distance_m=40.0, ate_slam_m=0.01, ate_slam_unaligned_m=0.012, ate_odom_m=0.2,
        ate_odom_unaligned_m=0.3, ate_ratio=20.0, nees_mean=3.2, nees_ratio=3.2 / 3, nees_steps_in_band=0.9,
        nees_tau=20.0, nees_n_eff=75.0, nees_band_lo=2.2, nees_band_hi=4.0, nees_in_band=True, true_landmarks=9,
        landmarks=9, landmarks_matched=9, duplicates=0, spurious=0, landmark_rmse_m=0.01, iou_occupied=0.8,
        collided=False, lost_steps=0, lost_events=0, relocalisations=0, scan_match_updates=0, wall_s=1.0,
    )  # fmt: skip
    base.update(kw)
    return StressRun(**base)  # type: ignore[arg-type]


def _verdict(runs: list[StressRun], target: str) -> bool:
    (c,) = [c for c in check_targets(runs) if c.target.startswith(target)]
    return c.passed


@pytest.mark.parametrize(
    ("kw", "target", "passed"),
    [
        ({"ate_slam_m": 0.0199}, "ATE aligned <= 0.02", True),
        ({"ate_slam_m": 0.0201}, "ATE aligned <= 0.02", False),
        ({"ate_ratio": 9.9}, "odom/SLAM ATE >= 10", False),
        ({"duplicates": 1}, "<= 1 duplicate", True),
        ({"duplicates": 2}, "<= 1 duplicate", False),
        ({"spurious": 1}, "0 spurious", False),
        ({"collided": True}, "no collisions", False),
        ({"world": "office", "ate_slam_m": 0.049, "ate_ratio": 3.0}, "ATE aligned <= 0.05", True),
        ({"world": "office", "ate_slam_m": 0.051}, "ATE aligned <= 0.05", False),
        ({"world": "random-0-p0", "ate_ratio": 2.9}, "odom/SLAM ATE >= 3", False),
        ({"world": "turtlebot3_world-nopillars", "collided": True}, "no collisions", False),
        ({"sensing": "harsh", "ate_slam_m": 0.099}, "ATE aligned <= 0.1", True),
        ({"sensing": "harsh", "ate_slam_m": 0.101}, "ATE aligned <= 0.1", False),
        ({"sensing": "harsh", "duplicates": 2}, "<= 2 duplicate", True),
        ({"sensing": "harsh", "duplicates": 3}, "<= 2 duplicate", False),
    ],
)
def test_targets_thresholds(kw: dict[str, object], target: str, passed: bool) -> None:
    # one bad seed among five good ones decides a per-seed target
    runs = [_run(seed=i, **{k: v for k, v in kw.items() if k in ("world", "sensing")}) for i in range(4)]
    assert _verdict([*runs, _run(seed=4, **kw)], target) is passed


@pytest.mark.parametrize(("values", "passed"), [([6.1] * 5, False), ([1.4] * 5, False), ([5.9] * 5, True),
                                                ([3.2] * 4 + [8.0], True), ([1.7] * 4 + [1.0], True)])  # fmt: skip
def test_mean_nees_target_is_on_the_mean_over_runs(values: list[float], passed: bool) -> None:
    runs = [_run(seed=i, nees_mean=v, nees_ratio=v / 3) for i, v in enumerate(values)]
    assert _verdict(runs, "mean NEES") is passed


def test_targets_apply_per_cell() -> None:
    checks = check_targets([_run(sensing="ideal"), _run(world="office"), _run()])
    assert {c.world for c in checks} == {"office", "turtlebot3_world"}  # ideal is an ablation: no targets
    assert len([c for c in checks if c.world == "turtlebot3_world"]) == 6
    assert "| pybullet | datasheet | office | 1 |" in markdown_table([_run(world="office")])


def test_csv_round_trip(tmp_path) -> None:
    runs = [_run(), _run(seed=1, landmark_rmse_m=float("nan"), collided=True, nees_in_band=False)]
    write_csv(runs, tmp_path / "s.csv")
    back = read_csv(tmp_path / "s.csv")
    assert back[0] == runs[0]
    assert back[1].collided is True and back[1].nees_in_band is False and math.isnan(back[1].landmark_rmse_m)
    assert dataclasses.replace(back[1], landmark_rmse_m=0.0) == dataclasses.replace(runs[1], landmark_rmse_m=0.0)
    old = (tmp_path / "s.csv").read_text().splitlines()  # a CSV from before the 'ended' column
    (tmp_path / "old.csv").write_text("\n".join(",".join(line.split(",")[:-1]) for line in old) + "\n")
    assert read_csv(tmp_path / "old.csv")[0] == runs[0]
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="missing columns"):
        read_csv(tmp_path / "bad.csv")


def test_short_runs_end_to_end_are_scored_against_the_drawn_world() -> None:
    cases = [
        StressCase("kinematic", "turtlebot3_world", "harsh", 3, 0.2),
        StressCase("kinematic", "office", "ideal", 1, 0.1),
    ]
    seen: list[StressRun] = []
    runs = run_matrix(cases, jobs=1, on_result=seen.append)
    assert runs == seen and [r.world for r in runs] == ["turtlebot3_world", "office"]
    tb3, office = runs
    assert tb3.steps == 60 and office.steps == 30 and tb3.sensing == "harsh"
    assert tb3.true_landmarks == 9 and office.true_landmarks == 0 and office.landmarks == 0
    assert not tb3.collided and tb3.ended == "time" and tb3.ate_slam_m < 0.05 and tb3.distance_m > 1.0
    assert tb3.noise_model == "nominal" and tb3.scan_match == "auto" and office.scan_match == "auto"
    assert office.scan_match_updates > 0  # no pillars: "auto" localises against the walls


def test_score_uses_the_backends_true_world(monkeypatch: pytest.MonkeyPatch) -> None:
    from navgym.eval import slam_eval

    tour = slam_eval.run_tour(2, 0.05, backend="kinematic", close=False, sensing="harsh")
    try:
        truth = slam_eval.true_world(tour.env)
        radii = truth.cylinders[:, 2]
        assert not np.allclose(radii, tour.world.cylinders[:, 2])  # drawn per episode, +-10 mm
        assert np.allclose(radii, tour.env.get_wrapper_attr("backend").sensing_truth.pillar_radii_m)
        seen = []
        real = slam_eval.map_quality
        monkeypatch.setattr(slam_eval, "map_quality", lambda g, w, s: seen.append(w) or real(g, w, s))
        slam_eval.score_tour(tour)
        assert seen == [truth]
    finally:
        tour.env.close()


def test_process_pool_returns_runs_in_case_order() -> None:
    cases = [StressCase("kinematic", "random-0-p0", "datasheet", s, 0.05, (("scan_match", True),)) for s in (4, 5)]
    runs = run_matrix(cases, jobs=2)
    assert [r.seed for r in runs] == [4, 5] and all(r.scan_match == "on" and r.steps == 15 for r in runs)
    assert all(r.scan_match_updates > 0 for r in runs)


def test_cli_matrix_options_need_matrix(capsys: pytest.CaptureFixture[str]) -> None:
    from navgym.cli import main

    assert main(["slam-eval", "--worlds", "office", "--backend", "kinematic", "-q"]) == 1
    assert "need --matrix" in capsys.readouterr().err
    assert main(["slam-eval", "--matrix", "--jobs", "0", "-q"]) == 1
    assert "--jobs must be >= 1" in capsys.readouterr().err


def test_cli_matrix_writes_csv_and_markdown(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    from navgym.cli import main

    argv = ["slam-eval", "--matrix", "--seeds", "1", "--minutes", "0.02", "--sensing", "datasheet", "--worlds"]
    argv += ["office", "--backends", "kinematic", "--jobs", "1", "--out", str(tmp_path), "-q"]
    status = main(argv)
    out = capsys.readouterr().out
    assert status == 1  # a 1-second tour cannot beat odometry by 3x: the target fails and the status says so
    assert "| kinematic | datasheet | office | 1 |" in out and "FAIL" in out
    md = (tmp_path / "stress.md").read_text()
    assert md.startswith(out.strip()) and "| kinematic | datasheet | office | 0 | 6 |" in md
    (run,) = read_csv(tmp_path / "stress.csv")
    assert run.world == "office" and run.steps == 6


def test_run_case_copies_the_score_and_the_tour_into_its_columns(monkeypatch: pytest.MonkeyPatch) -> None:
    """run_case on a fake tour and score: every column that has a score field of the same name carries its
    value, the rest come from the tour, the settings and the NEES statistics (no simulator needed)."""
    from types import SimpleNamespace

    from navgym.eval import stress
    from navgym.eval.slam_eval import TourScore

    closed: list[bool] = []
    settings = SimpleNamespace(noise_model="nominal", scan_match="auto")
    env = SimpleNamespace(get_wrapper_attr=lambda name: settings, close=lambda: closed.append(True))
    lost = np.array([False, True, True, False, True])
    tour = SimpleNamespace(
        env=env, nees=np.full(50, 3.0), lost=lost, steps=50, distance_m=4.5, relocalisations=2,
        scan_match_updates=7, ended="time",
    )  # fmt: skip
    names = [f.name for f in dataclasses.fields(TourScore)]
    values: dict[str, object] = {n: 0.001 * (i + 1) for i, n in enumerate(names)}
    values.update(true_landmarks=9, landmarks=8, landmarks_matched=7, duplicates=1, spurious=2, n_nis=3)
    values.update(collided=True, map=SimpleNamespace(iou_occupied=0.77))
    score = SimpleNamespace(**values)
    monkeypatch.setattr(stress, "run_tour", lambda *a, **k: tour)
    monkeypatch.setattr(stress, "score_tour", lambda t: score)
    run = stress.run_case(StressCase("kinematic", "turtlebot3_world", "datasheet", 4, minutes=0.2))
    shared = {f.name for f in dataclasses.fields(StressRun)} & set(names) - {"distance_m"}
    assert len(shared) == 11
    for name in shared:
        assert getattr(run, name) == values[name], name
    assert run.distance_m == 4.5 and run.iou_occupied == 0.77 and run.steps == 50
    assert run.ate_ratio == pytest.approx(values["ate_odom_m"] / values["ate_slam_m"])  # type: ignore[operator]
    assert (run.lost_steps, run.lost_events, run.relocalisations, run.ended) == (3, 2, 2, "time")
    assert (run.noise_model, run.scan_match, run.seed, closed) == ("nominal", "auto", 4, [True])
