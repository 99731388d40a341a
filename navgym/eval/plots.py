"""Report figures (matplotlib, Agg canvas only: no pyplot state, no display needed).

Each function draws one PNG of the SLAM report: trajectories with 3-sigma pose ellipses, landmarks with
3-sigma ellipses over the true pillars, the occupancy map, and NEES over time with its chi-square band.
"Three sigma" ellipses are the contours at Mahalanobis distance 3 (they hold 98.9 % of a 2D Gaussian).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Ellipse, Polygon

from navgym.geometry import FloatArray
from navgym.slam.grid import OccupancyGrid
from navgym.worlds import World

__all__ = [
    "covariance_ellipse",
    "plot_agent_comparison",
    "plot_landmarks",
    "plot_map",
    "plot_nees",
    "plot_scenario",
    "plot_trajectories",
]

_GT, _ODOM, _SLAM = "#222222", "#d62728", "#1f77b4"


def covariance_ellipse(mean_xy: FloatArray, cov: FloatArray, n_sigma: float = 3.0, **kw: Any) -> Ellipse:
    """The ``n_sigma`` contour of a 2D Gaussian as a matplotlib patch (axes from the eigenvectors)."""
    c = np.asarray(cov, dtype=np.float64)[:2, :2]
    vals, vecs = np.linalg.eigh(0.5 * (c + c.T))
    vals = np.clip(vals, 0.0, None)
    angle = float(np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1])))
    w, h = 2.0 * n_sigma * np.sqrt(vals[1]), 2.0 * n_sigma * np.sqrt(vals[0])
    return Ellipse((float(mean_xy[0]), float(mean_xy[1])), w, h, angle=angle, **kw)


def _magnification(size_m: float, target_m: float) -> float:
    """A round factor (1, 2, 5, 10, 20, ...) that brings a patch of ``size_m`` near ``target_m`` (>= 1)."""
    if not (np.isfinite(size_m) and size_m > 0) or size_m >= target_m:
        return 1.0
    raw = target_m / size_m
    decade = 10.0 ** np.floor(np.log10(raw))
    return float(max(f * decade for f in (1.0, 2.0, 5.0) if f * decade <= raw))


def _figure(size: tuple[float, float] = (8.0, 6.0)) -> tuple[Figure, Axes]:
    fig = Figure(figsize=size, dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot(1, 1, 1)


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


def _draw_world(ax: Axes, world: World | None, *, pillars: bool = True) -> None:
    if world is None:
        return
    for poly in world.polygons:
        ax.add_patch(Polygon(poly, closed=True, facecolor="#c8c8c8", edgecolor="#9a9a9a", lw=0.5, zorder=0))
    if pillars:
        for x, y, r in world.cylinders:
            ax.add_patch(Circle((x, y), r, facecolor="#c8c8c8", edgecolor="#707070", lw=0.8, zorder=0))


def _frame(ax: Axes, world: World | None, pts: Sequence[FloatArray]) -> None:
    if world is not None:
        xmin, ymin, xmax, ymax = world.bounds
    else:
        allp = np.vstack([np.asarray(p)[:, :2] for p in pts if len(p)])
        (xmin, ymin), (xmax, ymax) = allp.min(axis=0) - 0.5, allp.max(axis=0) + 0.5
    _xy_axes(ax, (xmin - 0.1, xmax + 0.1), (ymin - 0.1, ymax + 0.1))
    ax.grid(True, lw=0.3, alpha=0.5)


def _xy_axes(ax: Axes, xlim: tuple[float, float], ylim: tuple[float, float]) -> None:
    """Limits, equal aspect and the x / y [m] labels of a map-frame plot."""
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _finish(fig: Figure, ax: Axes, title: str, path: str | Path) -> Path:
    """Title, the upper-left legend of a map-frame plot, and the PNG written to ``path``."""
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    return _save(fig, path)


def plot_trajectories(
    path: str | Path,
    gt: FloatArray | None,
    odom: FloatArray,
    est: FloatArray,
    est_pose_covs: FloatArray,
    *,
    world: World | None = None,
    n_ellipses: int = 12,
    title: str = "Trajectories",
) -> Path:
    """Ground truth (if known), odometry and SLAM paths (N, 3), with 3-sigma position ellipses of the
    SLAM pose (``est_pose_covs`` (N, 3, 3)) at ``n_ellipses`` evenly spaced times."""
    fig, ax = _figure()
    _draw_world(ax, world)
    if gt is not None:
        ax.plot(gt[:, 0], gt[:, 1], color="#9a9a9a", lw=3.2, label="ground truth", zorder=3, solid_capstyle="round")
    ax.plot(odom[:, 0], odom[:, 1], color=_ODOM, lw=1.0, ls="--", label="odometry only", zorder=2)
    ax.plot(est[:, 0], est[:, 1], color=_SLAM, lw=0.9, label="EKF-SLAM", zorder=4)
    idx = np.linspace(0, len(est) - 1, n_ellipses + 1).astype(int)[1:] if len(est) > 1 else np.zeros(0, dtype=int)
    if len(idx):
        major = float(np.mean([np.sqrt(max(np.linalg.eigvalsh(est_pose_covs[i][:2, :2])[-1], 0.0)) for i in idx]))
        k = _magnification(6.0 * major, target_m=0.2)
        for j, i in enumerate(idx):
            ax.add_patch(
                covariance_ellipse(
                    est[i],
                    est_pose_covs[i],
                    n_sigma=3.0 * k,
                    facecolor="none",
                    edgecolor=_SLAM,
                    lw=1.1,
                    zorder=5,
                    label=(f"SLAM 3σ position ellipse (x{k:g})" if k != 1 else "SLAM 3σ position ellipse")
                    if j == 0
                    else None,
                )
            )
            ax.plot(*est[i, :2], ".", color=_SLAM, ms=3, zorder=5)
    ax.plot(*est[0, :2], marker="o", color="green", ms=6, ls="", label="start", zorder=6)
    _frame(ax, world, [odom, est] + ([gt] if gt is not None else []))
    return _finish(fig, ax, title, path)


def plot_landmarks(
    path: str | Path,
    est_xy: FloatArray,
    est_covs: FloatArray,
    *,
    world: World | None = None,
    zoom_half_m: float = 0.35,
    title: str = "Landmarks",
) -> Path:
    """Estimated landmarks (N, 2) with 3-sigma ellipses (N, 2, 2) over the true pillars (left) and each
    estimate's offset from its nearest true pillar in centimetres with its 3-sigma ellipse (right), so
    errors of a few centimetres are visible."""
    fig = Figure(figsize=(11.0, 5.2), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    ax, az = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.45, 1.0]})
    _draw_world(ax, world)
    e = np.asarray(est_xy, dtype=np.float64).reshape(-1, 2)
    c = np.asarray(est_covs, dtype=np.float64).reshape(-1, 2, 2)
    ax.plot(e[:, 0], e[:, 1], "+", color=_SLAM, ms=9, mew=1.5, label=f"estimated ({len(e)}; 3σ on the right)", zorder=4)
    for i in range(len(e)):
        ax.add_patch(covariance_ellipse(e[i], c[i], facecolor="none", edgecolor=_SLAM, lw=1.0, zorder=5))
    _frame(ax, world, [e])
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=8)
    # right panel: every estimate relative to its nearest true pillar, in cm, with its 3-sigma ellipse
    if world is not None and len(world.cylinders) and len(e):
        true = world.cylinders[:, :2]
        nearest = np.argmin(np.linalg.norm(e[:, None] - true[None], axis=2), axis=1)
        off_cm = 100.0 * (e - true[nearest])
        for i in range(len(e)):
            col = f"C{i % 10}"
            az.add_patch(covariance_ellipse(off_cm[i], 1e4 * c[i], facecolor="none", edgecolor=col, lw=1.0))
            tx, ty = true[nearest[i]]
            az.plot(*off_cm[i], "+", color=col, ms=8, mew=1.4, label=f"({tx:+.1f}, {ty:+.1f})")
        az.legend(title="true pillar", fontsize=7, title_fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
        lim = max(3.0, 1.15 * float(np.max(np.abs(off_cm) + 300.0 * np.sqrt(np.max(c, axis=(1, 2))[:, None]))))
        lim = min(lim, 100.0 * zoom_half_m)
        az.axhline(0.0, color=_GT, lw=0.6)
        az.axvline(0.0, color=_GT, lw=0.6)
        az.set_xlim(-lim, lim)
        az.set_ylim(-lim, lim)
        az.set_aspect("equal")
        az.grid(True, lw=0.3, alpha=0.5)
        az.set_xlabel("x error [cm]")
        az.set_ylabel("y error [cm]")
        az.set_title("estimate - nearest true pillar, with 3σ")
    else:
        az.set_axis_off()
    return _save(fig, path)


def plot_map(
    path: str | Path,
    grid: OccupancyGrid,
    *,
    world: World | None = None,
    traj: FloatArray | None = None,
    landmarks: FloatArray | None = None,
    title: str = "Occupancy grid (EKF-SLAM pose)",
) -> Path:
    """The occupancy grid in map_server shades (white free, black occupied, grey unknown), with the
    true obstacle outlines, the SLAM path and the landmark estimates on top."""
    fig, ax = _figure()
    p = grid.probability()
    img = np.where(grid.observed, 1.0 - p, 0.8)
    ax.imshow(
        img,
        origin="lower",
        extent=grid.extent_m,
        cmap="gray",
        vmin=0.0,
        vmax=1.0,
        interpolation="nearest",
        zorder=0,
    )
    if world is not None:
        for poly in world.polygons:
            ax.add_patch(Polygon(poly, closed=True, fill=False, edgecolor="#ff7f0e", lw=0.6, zorder=2))
        for x, y, r in world.cylinders:
            ax.add_patch(Circle((x, y), r, fill=False, edgecolor="#ff7f0e", lw=0.6, zorder=2))
        ax.plot([], [], color="#ff7f0e", lw=0.6, label="true obstacles")
    if traj is not None:
        ax.plot(traj[:, 0], traj[:, 1], color=_SLAM, lw=0.7, alpha=0.8, label="SLAM path", zorder=3)
    if landmarks is not None and len(landmarks):
        ax.plot(landmarks[:, 0], landmarks[:, 1], "+", color="#2ca02c", ms=8, mew=1.4, label="landmarks", zorder=4)
    xmin, xmax, ymin, ymax = grid.extent_m
    if world is not None:
        bx0, by0, bx1, by1 = world.bounds
        xmin, xmax, ymin, ymax = max(xmin, bx0 - 0.2), min(xmax, bx1 + 0.2), max(ymin, by0 - 0.2), min(ymax, by1 + 0.2)
    _xy_axes(ax, (xmin, xmax), (ymin, ymax))
    return _finish(fig, ax, title, path)


def plot_nees(
    path: str | Path,
    stamps_s: FloatArray,
    nees_values: FloatArray,
    band: tuple[float, float],
    *,
    dof: int = 3,
    average: float | None = None,
    average_band: tuple[float, float] | None = None,
    title: str = "Pose NEES",
) -> Path:
    """NEES per step (log scale) with the 95 % chi-square band of one sample and, if given, the run's
    average NEES with the band that applies to it."""
    fig, ax = _figure((9.0, 4.2))
    t = np.asarray(stamps_s, dtype=np.float64)
    v = np.asarray(nees_values, dtype=np.float64)
    ok = np.isfinite(v) & (v > 0)
    ax.semilogy(t[ok], v[ok], color=_SLAM, lw=0.6, label="NEES per step")
    ax.axhspan(band[0], band[1], color="#2ca02c", alpha=0.12, label=f"95 % band, χ²({dof}) one step")
    ax.axhline(dof, color="#2ca02c", lw=0.8, ls="--", label=f"expected = {dof}")
    if average is not None and np.isfinite(average):
        ax.axhline(average, color="#d62728", lw=1.2, label=f"average NEES = {average:.2f}")
    if average_band is not None:
        for b in average_band:
            ax.axhline(b, color="#d62728", lw=0.6, ls=":")
    inside = float(np.mean((v[ok] >= band[0]) & (v[ok] <= band[1]))) if np.any(ok) else float("nan")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("NEES (x, y, θ)")
    ax.set_title(f"{title}: {100 * inside:.1f} % of steps inside the one-step band")
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(loc="upper right", fontsize=8, ncol=2)
    return _save(fig, path)


def plot_scenario(
    path: str | Path,
    world: World,
    start: FloatArray,
    goal_xy: FloatArray,
    *,
    goal_tolerance_m: float,
    title: str,
    pedestrian_xy: FloatArray | None = None,
    pedestrian_radius_m: FloatArray | None = None,
    pedestrian_loops: Sequence[FloatArray] = (),
) -> Path:
    """One scenario episode: the world, the start pose (disc of the robot's radius and a heading arrow), the
    goal with its success circle, and optionally people at t = 0 (discs) on their walking loops (dashed)."""
    from navgym.constants import ROBOT_RADIUS_M

    xmin, ymin, xmax, ymax = world.bounds
    aspect = (ymax - ymin) / max(xmax - xmin, 1e-9)
    fig, ax = _figure((9.0, max(3.0, min(9.0, 9.0 * aspect + 1.0))))
    _draw_world(ax, world)
    for loop in pedestrian_loops:
        lp = np.vstack([loop, loop[:1]])
        ax.plot(lp[:, 0], lp[:, 1], ls="--", lw=0.8, color="#9467bd", zorder=1)
    if pedestrian_xy is not None and len(pedestrian_xy):
        radii = np.broadcast_to(
            np.asarray(pedestrian_radius_m if pedestrian_radius_m is not None else 0.25), (len(pedestrian_xy),)
        )
        for (x, y), r in zip(np.asarray(pedestrian_xy), radii, strict=True):
            ax.add_patch(Circle((x, y), float(r), facecolor="#c5b0d5", edgecolor="#9467bd", lw=0.8, zorder=2))
        ax.plot([], [], "o", color="#c5b0d5", mec="#9467bd", label=f"people at t = 0 ({len(pedestrian_xy)})")
    sx, sy, th = (float(v) for v in np.asarray(start, dtype=np.float64)[:3])
    ax.add_patch(Circle((sx, sy), ROBOT_RADIUS_M, facecolor="#2ca02c", edgecolor="k", lw=0.8, zorder=3))
    ax.arrow(sx, sy, 0.4 * np.cos(th), 0.4 * np.sin(th), width=0.03, color="k", zorder=4, length_includes_head=True)
    gx, gy = (float(v) for v in np.asarray(goal_xy, dtype=np.float64)[:2])
    ax.add_patch(Circle((gx, gy), goal_tolerance_m, facecolor="none", edgecolor="#d62728", lw=1.2, zorder=3))
    ax.plot([sx], [sy], "o", color="#2ca02c", mec="k", label="start (robot footprint, heading)")
    ax.plot([gx], [gy], "*", color="#d62728", ms=12, zorder=4, label=f"goal (success radius {goal_tolerance_m} m)")
    _frame(ax, world, [])
    return _finish(fig, ax, title, path)


def plot_agent_comparison(
    path: str | Path,
    rows: Sequence[dict[str, Any]],
    marks: dict[str, tuple[bool, bool]],
    *,
    title: str,
) -> Path:
    """Bars of success rate, SPL, SCT and collision rate per agent with their 95 % intervals (rows of
    :func:`navgym.eval.compare.summarize`); ``marks[agent] = (success differs, SPL differs)`` from the
    reference significantly puts a ``*`` above that agent's success / SPL bar."""
    from matplotlib import colormaps

    metrics = [("success", "success rate"), ("spl", "SPL"), ("sct", "SCT"), ("collision", "collision rate")]
    fig = Figure(figsize=(3.6 * len(metrics), 3.8), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(metrics))
    names = [str(r["agent"]) for r in rows]
    colors = colormaps["tab10"](np.arange(len(names)) % 10)
    for ax, (key, label) in zip(axes, metrics, strict=True):
        m = np.array([r[key][0] for r in rows], dtype=np.float64)
        lo = np.array([r[key][1] if np.isfinite(r[key][1]) else r[key][0] for r in rows], dtype=np.float64)
        hi = np.array([r[key][2] if np.isfinite(r[key][2]) else r[key][0] for r in rows], dtype=np.float64)
        m0 = np.nan_to_num(m)
        err = np.clip(np.nan_to_num(np.vstack([m - lo, hi - m])), 0.0, None)
        ax.bar(names, m0, yerr=err, capsize=4, color=colors)
        which = {"success": 0, "spl": 1}.get(key)
        for i, a in enumerate(names):
            if which is not None and marks.get(a, (False, False))[which]:
                ax.text(i, min(1.0, float(np.nan_to_num(hi[i]))) + 0.03, "*", ha="center", fontsize=14)
        ax.set_ylim(0, 1.12)
        ax.set_title(label)
        ax.tick_params(axis="x", rotation=30)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"{title} (95 % CI; * differs from the reference at 5 %)")
    return _save(fig, path)
