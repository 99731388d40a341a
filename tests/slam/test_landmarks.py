"""Landmark extraction (section 4.2): circle fit against its Cramer-Rao bound, cluster rules,
rejection of walls and corners, and detections in turtlebot3_world against the true pillars."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from navgym.constants import SCAN_OFFSET_X_M
from navgym.geometry import se2_compose, se2_inverse, transform_points
from navgym.robot.sensor_models import LidarConfig, lidar_measure
from navgym.slam.circle_fit import center_covariance_nb, line_sse_nb, mean_inscribed_angle_nb
from navgym.slam.clustering import is_closed
from navgym.slam.landmarks import LandmarkConfig, extract_landmarks, fit_circle, fit_circle_known_radius
from navgym.slam.types import Detection
from navgym.worlds import World, make_world

SIGMA = 0.01  # 1 cm point noise
R_PILLAR = 0.15


def _box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def _scan(world: World, pose: np.ndarray, rng: np.random.Generator, noise: str = "lds01"):
    """(scan, valid) as the LDS-01 would report them at robot ``pose``."""
    lc = LidarConfig(noise=noise)  # type: ignore[arg-type]
    sp = se2_compose(pose, np.array([SCAN_OFFSET_X_M, 0.0, 0.0]))
    true = world.ray_cast(sp[:2], sp[2] + lc.angles_rad, lc.max_range_m)
    return lidar_measure(true, rng, lc)


def _xy(d: Detection) -> np.ndarray:
    return d.z[0] * np.array([np.cos(d.z[1]), np.sin(d.z[1])])


def _arc(rng: np.random.Generator, arc_deg: float, n: int, center: np.ndarray, radius: float, sigma: float):
    """n points on an arc facing the origin (the sensor), radial noise sigma."""
    th = np.deg2rad(np.linspace(-arc_deg / 2, arc_deg / 2, n)) + np.arctan2(-center[1], -center[0])
    rr = radius + rng.normal(0.0, sigma, n)
    return center + rr[:, None] * np.stack([np.cos(th), np.sin(th)], axis=1)


def _crlb(arc_deg: float, n: int, sigma: float, radius_known: bool) -> np.ndarray:
    """Cramer-Rao bound of (a, b[, R]) for radial Gaussian noise: sigma^2 (J^T J)^-1, J_i = -[n_i, (1)]."""
    th = np.deg2rad(np.linspace(-arc_deg / 2, arc_deg / 2, n))
    jac = np.stack([-np.cos(th), -np.sin(th)] + ([] if radius_known else [-np.ones(n)]), axis=1)
    return sigma**2 * np.linalg.inv(jac.T @ jac)


# ------------------------------------------------------------------------------------------ fit
@pytest.mark.parametrize("arc_deg", [10.0, 30.0, 90.0, 180.0, 300.0])
def test_fit_circle_exact_without_noise(arc_deg: float) -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        c = rng.uniform(-5, 5, 2)
        r = rng.uniform(0.05, 3.0)
        pts = _arc(rng, arc_deg, int(rng.integers(3, 50)), c, r, 0.0)
        fit = fit_circle(pts)
        assert np.allclose(fit.center, c, atol=1e-8 * max(1.0, r))
        assert fit.radius_m == pytest.approx(r, abs=1e-8 * max(1.0, r))
        assert fit.residual_m < 1e-8


@pytest.mark.parametrize(("arc_deg", "n"), [(90.0, 100), (120.0, 100), (120.0, 30)])
def test_fit_circle_is_efficient_and_unbiased_on_noisy_arcs(arc_deg: float, n: int) -> None:
    """RMS errors of the free fit within 30 % of the Cramer-Rao bound; radius bias insignificant.

    (Shorter arcs (60 degrees even with 400 points) leave the small-noise regime: the bound itself exceeds ~R/10 and
    no 3-parameter fit can reach 1 cm; see the known-radius test below for 30-degree arcs.)
    """
    rng = np.random.default_rng(2)
    trials = 300
    errs_c, errs_r = [], []
    for _ in range(trials):
        c = rng.uniform(0.5, 3.0) * np.array([np.cos(b := rng.uniform(-np.pi, np.pi)), np.sin(b)])
        fit = fit_circle(_arc(rng, arc_deg, n, c, R_PILLAR, SIGMA))
        errs_c.append(np.sum((fit.center - c) ** 2))
        errs_r.append(fit.radius_m - R_PILLAR)
    bound = _crlb(arc_deg, n, SIGMA, radius_known=False)
    assert np.sqrt(np.mean(errs_c)) < 1.3 * np.sqrt(bound[0, 0] + bound[1, 1])
    assert np.sqrt(np.mean(np.square(errs_r))) < 1.3 * np.sqrt(bound[2, 2])
    assert abs(np.mean(errs_r)) < 4.0 * np.std(errs_r) / np.sqrt(trials)
    if arc_deg >= 120.0 and n >= 100:  # where the bound itself allows it: centre and radius to under 1 cm
        assert np.sqrt(np.mean(errs_c)) < 0.01
        assert np.sqrt(np.mean(np.square(errs_r))) < 0.01


@pytest.mark.parametrize("arc_deg", [30.0, 60.0, 90.0, 120.0])
def test_known_radius_fit_recovers_centre_under_1cm_on_30_to_120_degree_arcs(arc_deg: float) -> None:
    rng = np.random.default_rng(3)
    n, trials = 100, 300
    sq = []
    for _ in range(trials):
        c = rng.uniform(0.5, 3.0) * np.array([np.cos(b := rng.uniform(-np.pi, np.pi)), np.sin(b)])
        fit = fit_circle_known_radius(_arc(rng, arc_deg, n, c, R_PILLAR, SIGMA), R_PILLAR)
        sq.append(np.sum((fit.center - c) ** 2))
    rms = np.sqrt(np.mean(sq))
    bound = _crlb(arc_deg, n, SIGMA, radius_known=True)
    assert rms < 0.01
    assert rms < 1.3 * np.sqrt(np.trace(bound))


def test_fit_circle_collinear_points_give_infinite_radius() -> None:
    pts = np.stack([np.linspace(0, 1, 10), 2 * np.linspace(0, 1, 10) + 1], axis=1)
    fit = fit_circle(pts)
    assert not np.isfinite(fit.radius_m) or fit.radius_m > 1e6


def test_fit_circle_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="N >= 3"):
        fit_circle(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        fit_circle(np.array([[0.0, 0.0], [1.0, np.nan], [2.0, 1.0]]))


# ------------------------------------------------------------------------------------------ rejection
def _one_obstacle_world(polys: tuple[np.ndarray, ...] = (), cylinders: np.ndarray | None = None) -> World:
    cyl = np.zeros((0, 3)) if cylinders is None else cylinders
    return World("test", polys, cyl, bounds=(-4.0, -4.0, 4.0, 4.0))


@pytest.mark.parametrize("noise", ["none", "lds01"])
def test_walls_and_corners_give_no_landmark(noise: str) -> None:
    rng = np.random.default_rng(4)
    worlds = {
        "wall": _one_obstacle_world((_box(1.0, -2.0, 1.2, 2.0),)),
        "near wall": _one_obstacle_world((_box(0.4, -0.3, 0.6, 0.3),)),
        "convex corner": _one_obstacle_world((np.array([[0.8, 0.0], [1.2, -0.4], [1.6, 0.0], [1.2, 0.4]]),)),
        "concave corner": _one_obstacle_world((_box(1.0, -2.0, 1.2, 2.0), _box(-2.0, 1.0, 1.2, 1.2))),
    }
    for name, world in worlds.items():
        for theta in np.linspace(-np.pi, np.pi, 12, endpoint=False):
            scan, valid = _scan(world, np.array([0.0, 0.0, theta]), rng, noise)
            assert extract_landmarks(scan, valid) == [], f"{name} at theta={theta:.2f}"


def test_clusters_of_one_or_two_points_give_no_landmark() -> None:
    cfg = LandmarkConfig(min_points=3)
    for k in (1, 2):
        ranges = np.zeros(360)
        ranges[100 : 100 + k] = 1.0 - 0.01 * np.arange(k)
        assert extract_landmarks(ranges, ranges > 0, cfg) == []


def test_min_points_rejects_smaller_arcs() -> None:
    world = _one_obstacle_world(cylinders=np.array([[2.0, 0.0, R_PILLAR]]))
    scan, valid = _scan(world, np.zeros(3), np.random.default_rng(5), "none")
    n = int(valid.sum())
    assert len(extract_landmarks(scan, valid, LandmarkConfig(min_points=n))) == 1
    assert extract_landmarks(scan, valid, LandmarkConfig(min_points=n + 1)) == []


# ------------------------------------------------------------------------------------------ clustering
def test_wrap_around_merges_a_pillar_straddling_beam_0() -> None:
    world = _one_obstacle_world(cylinders=np.array([[1.2, 0.0, R_PILLAR]]))
    pose = np.array([0.0, 0.0, 0.0])
    scan, valid = _scan(world, pose, np.random.default_rng(6), "none")
    hit = np.flatnonzero(valid)
    assert 0 in hit and 359 in hit  # the pillar really straddles beam 0
    dets = extract_landmarks(scan, valid)
    assert len(dets) == 1
    assert dets[0].point_count == hit.size
    assert np.allclose(_xy(dets[0]), [1.2, 0.0], atol=0.003)
    # the same scan rotated by 180 degrees (no wrap) gives the same detection, rotated
    rolled = extract_landmarks(np.roll(scan, 180), np.roll(valid, 180), LandmarkConfig(sensor_offset_xy=(0.0, 0.0)))
    direct = extract_landmarks(scan, valid, LandmarkConfig(sensor_offset_xy=(0.0, 0.0)))
    assert len(rolled) == 1
    assert rolled[0].z[0] == pytest.approx(direct[0].z[0], abs=1e-9)
    assert abs(np.angle(np.exp(1j * (rolled[0].z[1] - direct[0].z[1] - np.pi)))) < 1e-9


def test_a_single_invalid_beam_does_not_split_a_pillar_two_do() -> None:
    world = _one_obstacle_world(cylinders=np.array([[0.0, 0.8, R_PILLAR]]))
    scan, valid = _scan(world, np.zeros(3), np.random.default_rng(7), "none")
    hit = np.flatnonzero(valid)
    mid = hit[len(hit) // 2]
    one = valid.copy()
    one[mid] = False
    dets = extract_landmarks(np.where(one, scan, 0.0), one)
    assert len(dets) == 1 and dets[0].point_count == hit.size - 1
    strict = [d.point_count for d in extract_landmarks(np.where(one, scan, 0.0), one, LandmarkConfig(max_gap_beams=0))]
    assert hit.size - 1 not in strict  # with max_gap_beams=0 the drop splits the cluster
    two = one.copy()
    two[mid + 1] = False
    assert all(d.point_count < hit.size - 2 for d in extract_landmarks(np.where(two, scan, 0.0), two))


# ------------------------------------------------------------------------------------------ world
def _pillars_in_robot_frame(world: World, pose: np.ndarray) -> np.ndarray:
    return transform_points(se2_inverse(pose), world.cylinders[:, :2])


@pytest.mark.parametrize("pose", [(-2.0, -0.5, 0.0), (0.55, -0.55, 2.3), (-0.5, 1.6, -1.2)])
def test_turtlebot3_world_pillars_detected_where_they_are(pose: tuple[float, float, float]) -> None:
    world = make_world("turtlebot3_world")
    p = np.array(pose)
    truth = _pillars_in_robot_frame(world, p)
    rng = np.random.default_rng(8)
    for noise, tol in (("none", 0.005), ("lds01", 0.05)):
        found = set()
        for _ in range(10):
            scan, valid = _scan(world, p, rng, noise)
            for d in extract_landmarks(scan, valid):
                dist = np.linalg.norm(truth - _xy(d), axis=1)
                assert dist.min() < tol, f"{noise}: detection {d.z} is {dist.min():.3f} m from every pillar"
                found.add(int(dist.argmin()))
        # every pillar within 1.5 m whose surface the scan sees unoccluded is found
        scan, valid = _scan(world, p, rng, "none")
        sp = se2_compose(p, np.array([SCAN_OFFSET_X_M, 0.0, 0.0]))
        ang = sp[2] + LidarConfig().angles_rad
        hits = sp[:2] + np.where(valid, scan, np.nan)[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        for j, c in enumerate(world.cylinders):
            on = np.abs(np.linalg.norm(hits - c[:2], axis=1) - c[2]) < 0.003
            if np.linalg.norm(truth[j]) < 1.5 and on.sum() >= 6:
                assert j in found, f"{noise}: pillar {j} at {truth[j]} missed"


def test_turtlebot3_world_walls_produce_no_detection() -> None:
    world = make_world("turtlebot3_world")
    no_pillars = World("walls", world.polygons, np.zeros((0, 3)), world.bounds)
    rng = np.random.default_rng(9)
    for _ in range(60):
        while True:
            xy = rng.uniform([-2.8, -2.6], [2.8, 2.6])
            if world.is_free(xy, 0.2):
                break
        scan, valid = _scan(no_pillars, np.array([*xy, rng.uniform(-np.pi, np.pi)]), rng)
        assert extract_landmarks(scan, valid) == []


def test_detection_covariance_is_not_overconfident() -> None:
    """Pillar at 1.5 m, LDS-01 noise: sum of NEES over M detections below the chi^2(2M) 99 % quantile."""
    world = _one_obstacle_world(cylinders=np.array([[1.2, 0.9, R_PILLAR]]))
    pose = np.array([0.0, 0.0, 0.4])
    truth = _pillars_in_robot_frame(world, pose)[0]
    z_true = np.array([np.hypot(*truth), np.arctan2(truth[1], truth[0])])
    rng = np.random.default_rng(10)
    nees = []
    for _ in range(300):
        scan, valid = _scan(world, pose, rng)
        for d in extract_landmarks(scan, valid):
            e = d.z - z_true
            e[1] = np.angle(np.exp(1j * e[1]))
            nees.append(float(e @ np.linalg.solve(d.R, e)))
            assert np.all(np.linalg.eigvalsh(d.R) > 0)
    assert len(nees) > 250
    assert np.sum(nees) < chi2.ppf(0.99, 2 * len(nees))


def test_detection_is_in_robot_frame_with_sensor_offset() -> None:
    world = _one_obstacle_world(cylinders=np.array([[1.0, 1.0, R_PILLAR]]))
    pose = np.array([0.2, -0.1, np.pi / 3])
    scan, valid = _scan(world, pose, np.random.default_rng(11), "none")
    truth = _pillars_in_robot_frame(world, pose)[0]
    (d,) = extract_landmarks(scan, valid)
    assert np.allclose(_xy(d), truth, atol=0.003)
    (d0,) = extract_landmarks(scan, valid, LandmarkConfig(sensor_offset_xy=(0.0, 0.0)))
    assert np.allclose(_xy(d0) + np.array([SCAN_OFFSET_X_M, 0.0]), _xy(d), atol=1e-9)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="min_points"):
        LandmarkConfig(min_points=2)
    with pytest.raises(ValueError, match="cluster_threshold_m"):
        LandmarkConfig(cluster_threshold_m=0.0)
    with pytest.raises(ValueError, match="max_gap_beams"):
        LandmarkConfig(max_gap_beams=-1)


# ------------------------------------------------------------------------------------------ compiled kernels
def _beam_arc(center: np.ndarray, radius: float, beams: int = 360) -> tuple[np.ndarray, np.ndarray]:
    """(true ranges, unit beam directions) of the beams from the origin that hit the near side of a circle."""
    ang = np.arange(beams) * (2.0 * np.pi / beams)
    u = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    b = u @ center
    disc = b**2 - (center @ center - radius**2)
    hit = (disc > 0) & (b > 0)
    return b[hit] - np.sqrt(disc[hit]), u[hit]


@pytest.mark.parametrize("radius_fixed", [True, False])
def test_center_covariance_matches_monte_carlo_nees(radius_fixed: bool) -> None:
    """Range noise along each beam: the centre errors of the known-radius (or free) fit have mean NEES 2
    under the kernel's covariance, within the two-sided 99.9 % chi^2 band (small-noise regime)."""
    c = np.array([1.0, 0.5])
    r_true, u = _beam_arc(c, R_PILLAR)
    sigma = (0.01 / 3.0) * (1.0 + 0.5 * np.linspace(0.0, 1.0, r_true.size))  # unequal per-beam noise
    cov = center_covariance_nb(np.ascontiguousarray(r_true[:, None] * u), c[0], c[1], sigma, radius_fixed)
    rng = np.random.default_rng(12)
    nees = []
    for _ in range(1000):
        p = (r_true + rng.normal(0.0, sigma))[:, None] * u
        free = fit_circle(p)
        fit = fit_circle_known_radius(p, R_PILLAR, free.center) if radius_fixed else free
        e = fit.center - c
        nees.append(float(e @ np.linalg.solve(cov, e)))
    m = len(nees)
    lo, hi = chi2.ppf([0.0005, 0.9995], 2 * m) / m
    assert lo < np.mean(nees) < hi


def test_line_sse_and_inscribed_angle_kernels_match_geometry() -> None:
    rng = np.random.default_rng(13)
    for _ in range(50):
        pts = rng.normal(size=(int(rng.integers(3, 40)), 2))
        s = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
        assert line_sse_nb(pts) == pytest.approx(s[-1] ** 2, rel=1e-9, abs=1e-15)
        # inscribed angle theorem: every point on an arc of span a sees the chord under pi - a / 2
        span = rng.uniform(0.2, 1.9 * np.pi)
        c, r = rng.uniform(-3, 3, 2), rng.uniform(0.05, 2.0)
        th = np.sort(rng.uniform(0.0, span, int(rng.integers(3, 30))))
        th[0], th[-1] = 0.0, span
        arc = c + r * np.stack([np.cos(th), np.sin(th)], axis=1)
        assert mean_inscribed_angle_nb(arc) == pytest.approx(np.pi - span / 2, abs=1e-9)
    line = np.stack([np.linspace(0, 2, 9), 0.5 * np.linspace(0, 2, 9) - 1], axis=1)
    assert line_sse_nb(line) < 1e-25
    assert mean_inscribed_angle_nb(line) == pytest.approx(np.pi, abs=1e-6)


def test_partial_scan_is_open_and_detects_the_same_pillar() -> None:
    """A 180-beam half scan (angles given, not closed) sees the pillar the full scan sees, to 1e-9;
    a pillar cut by the end of an open scan is a clipped silhouette and gives nothing."""
    world = _one_obstacle_world(cylinders=np.array([[1.2, 0.3, R_PILLAR]]))
    scan, valid = _scan(world, np.zeros(3), np.random.default_rng(14), "lds01")
    angles = LidarConfig().angles_rad
    assert is_closed(angles) and is_closed(np.roll(angles, 77)) and not is_closed(angles[:180])
    (full,) = extract_landmarks(scan, valid)
    keep = np.r_[270:360, 0:90]  # -90 .. +89 degrees
    (half,) = extract_landmarks(scan[keep], valid[keep], angles_rad=np.unwrap(angles[keep]))
    assert np.allclose(half.z, full.z, atol=1e-9) and np.allclose(half.R, full.R, rtol=1e-9)
    hit = np.flatnonzero(valid)
    cut = np.arange(hit[len(hit) // 2], hit[len(hit) // 2] + 180)  # the scan starts inside the pillar
    assert extract_landmarks(scan[cut % 360], valid[cut % 360], angles_rad=angles[cut % 360]) == []


def test_strided_and_integer_inputs_give_the_same_detections() -> None:
    world = make_world("turtlebot3_world")
    scan, valid = _scan(world, np.array([-2.0, -0.5, 0.0]), np.random.default_rng(15))
    ref = extract_landmarks(scan, valid)
    assert len(ref) >= 3
    wide = np.zeros(720)
    wide[::2] = scan  # a non-contiguous view of the same ranges
    for got in (
        extract_landmarks(wide[::2], valid.astype(np.int8)),
        extract_landmarks(scan.astype(np.float32).astype(np.float64), valid, angles_rad=LidarConfig().angles_rad),
    ):
        assert len(got) == len(ref)
        for a, b in zip(got, ref, strict=True):
            assert np.allclose(a.z, b.z, atol=1e-9) and np.allclose(a.R, b.R, rtol=1e-9)
            assert a.point_count == b.point_count


def test_fit_circle_through_three_points_is_the_circumcircle() -> None:
    """Three points: the algebraic fit's null vector is the circle through them (perpendicular bisectors)."""
    rng = np.random.default_rng(16)
    for _ in range(200):
        a, b, c = rng.uniform(-3, 3, (3, 2))
        d = 2 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]))
        if abs(d) < 0.1:
            continue  # nearly collinear: the circumcentre is ill-conditioned
        sq = (a @ a, b @ b, c @ c)
        ux = (sq[0] * (b[1] - c[1]) + sq[1] * (c[1] - a[1]) + sq[2] * (a[1] - b[1])) / d
        uy = (sq[0] * (c[0] - b[0]) + sq[1] * (a[0] - c[0]) + sq[2] * (b[0] - a[0])) / d
        fit = fit_circle(np.array([a, b, c]))
        r = np.hypot(a[0] - ux, a[1] - uy)
        assert np.allclose(fit.center, [ux, uy], atol=1e-8 * max(1.0, r))
        assert fit.radius_m == pytest.approx(r, rel=1e-8) and fit.residual_m < 1e-8 * max(1.0, r)
    line = np.stack([np.linspace(0, 1, 3), 2 * np.linspace(0, 1, 3) + 1], axis=1)
    assert not np.isfinite(fit_circle(line).radius_m)
