"""Library plotting never switches matplotlib's backend nor leaves pyplot figures behind (a notebook's
inline backend must survive ``navgym`` calls): every writer draws on an Agg canvas through the object API."""

from __future__ import annotations

from collections.abc import Iterator

import matplotlib
import numpy as np
import pytest


@pytest.fixture
def svg_backend() -> Iterator[None]:
    """A non-Agg backend that works headless, set the way a user would; restored afterwards."""
    import matplotlib.pyplot as plt

    before = matplotlib.get_backend()
    plt.close("all")
    matplotlib.use("svg")
    try:
        yield
    finally:
        plt.close("all")
        matplotlib.use(before)


def _assert_untouched() -> None:
    import matplotlib.pyplot as plt

    assert matplotlib.get_backend() == "svg"
    assert plt.get_fignums() == []


def test_planner_comparison_plot_keeps_the_backend(svg_backend: None, tmp_path) -> None:
    from navgym.eval.planner_compare import plot, random_obstacle_grid

    grid = random_obstacle_grid(np.random.default_rng(0), 0.1, shape=(40, 40))
    path = np.array([[0.1, 0.1], [1.0, 1.0], [1.9, 1.9]])
    rows = [
        {"map": m, "planner": p, "success_rate": 1.0, "length_ratio_to_astar": 1.0, "time_median_ms": 1.0}
        | {"expanded_mean": 10.0}
        for m in ("a", "b")
        for p in ("A*", "RRT")
    ]
    plot(tmp_path / "planners.png", grid, {"A*": path, "RRT": None}, rows, "one pair")
    assert (tmp_path / "planners.png").stat().st_size > 10_000
    _assert_untouched()


def test_learning_curve_keeps_the_backend(svg_backend: None, tmp_path) -> None:
    from navgym.agents.train import learning_curve_png

    npz = tmp_path / "evaluations.npz"
    steps = np.array([1000, 2000, 3000])
    np.savez(npz, timesteps=steps, results=np.array([[1.0, 2.0], [2.0, 3.0], [4.0, 5.0]]), successes=np.eye(3, 2))
    out = learning_curve_png(npz, tmp_path / "learning_curve.png")
    assert out.stat().st_size > 10_000
    _assert_untouched()


def test_compare_and_navigation_plots_keep_the_backend(svg_backend: None, tmp_path) -> None:
    from navgym.eval.compare import _plot as compare_plot
    from navgym.eval.episode import NavTrace
    from navgym.eval.navigation import navigation_plot

    xy = np.array([[0.0, 0.0], [1.0, 0.5]])
    navigation_plot(tmp_path / "navigation.png", [NavTrace(np.zeros(3), xy[-1], (xy,), xy, xy)])
    row = {"agent": "astar", "episodes": 2} | {k: (0.5, 0.2, 0.8) for k in ("success", "spl", "sct", "collision")}
    compare_plot([row], tmp_path / "compare.png")
    assert (tmp_path / "navigation.png").exists() and (tmp_path / "compare.png").exists()
    _assert_untouched()
