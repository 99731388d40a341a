"""The belief frame: the SLAM grid where it was observed, unknown elsewhere, the estimate and its ellipse."""

from __future__ import annotations

import numpy as np

from navgym.envs.render import (
    ELLIPSE_RGB,
    LANDMARK_RGB,
    OCCUPIED_RGB,
    ROBOT_RGB,
    TRUTH_RGB,
    UNKNOWN_RGB,
    TopDownRenderer,
)
from navgym.slam.grid import OccupancyGrid
from navgym.worlds import make_world


def test_belief_draws_the_grid_pose_ellipse_landmarks_and_truth() -> None:
    world = make_world("turtlebot3_world")
    r = TopDownRenderer(world, 0.02)
    cells = np.full((60, 60), -1)
    cells[10:50, 10:50] = 0  # free square x, y in [-1.0, 1.0) (origin -1.5, 5 cm cells)
    cells[40:44, 40:44] = 100  # an occupied block at x, y in [0.5, 0.7)
    grid = OccupancyGrid.from_array(cells, 0.05, (-1.5, -1.5))
    cov = np.diag([0.05**2, 0.02**2, 0.01])
    img = r.render_belief(
        grid,
        (0.0, -0.5, 0.0),
        cov,
        landmarks=np.array([[-0.6, 0.6]]),
        landmark_covs=np.array([np.eye(2) * 0.03**2]),
        true_pose=(0.3, -0.5, 0.0),
    )

    def px(x: float, y: float) -> tuple[int, ...]:
        row, col = r.to_pixels(np.array([[x, y]]))[0]
        return tuple(int(v) for v in img[row, col])

    assert px(0.6, 0.6) == OCCUPIED_RGB  # occupied cell of the SLAM grid
    assert px(-0.8, 0.0) == (255, 255, 255)  # free
    assert px(1.3, 1.3) == UNKNOWN_RGB  # never observed: unknown, not free
    assert px(-0.05, -0.5) == ROBOT_RGB  # the estimate (behind its heading tick), not the truth
    assert px(0.15 + 1e-3, -0.5) == ELLIPSE_RGB  # 3 sigma along x = 0.15 m
    assert px(-0.6, 0.6) == LANDMARK_RGB
    assert px(0.3 + 0.105, -0.5) == TRUTH_RGB  # the true pose as a ring of the robot radius


def test_the_slam_env_renders_its_belief_not_the_world() -> None:
    import gymnasium as gym

    import navgym  # noqa: F401
    from navgym.envs.render import GOAL_RGB

    env = gym.make("EKFNavFast-v0", render_mode="rgb_array")
    try:
        env.reset(seed=0)
        for _ in range(5):
            env.step(np.array([0.1, 0.0], dtype=np.float32))
        img = env.render()
        assert img is not None and img.dtype == np.uint8 and img.ndim == 3
        colours = {tuple(int(v) for v in c) for c in np.unique(img.reshape(-1, 3), axis=0)}
        assert UNKNOWN_RGB in colours  # space the SLAM map has not seen is drawn unknown (the world view has none)
        assert ROBOT_RGB in colours and ELLIPSE_RGB in colours and GOAL_RGB in colours
    finally:
        env.close()
