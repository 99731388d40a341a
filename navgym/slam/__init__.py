"""EKF-SLAM and occupancy-grid mapping (pure numpy; design document chapters 3-4).

- :mod:`navgym.slam.motion`: odometry motion model g, its Jacobians, wheel-space process noise (eq. 3.13-3.22)
- :mod:`navgym.slam.landmarks`: clustering + circle fit landmark extraction (section 4.2)
- :mod:`navgym.slam.ekf`: the filter (section 4.1, Algorithm 1; eq. 3.23-3.24, 4.3)
- :mod:`navgym.slam.grid`: the log-odds occupancy grid (eq. 4.4-4.7); :mod:`navgym.slam.map_io` map files
"""

from navgym.slam.ekf import EKFSLAM, EKFConfig, UpdateStats
from navgym.slam.grid import GridConfig, OccupancyGrid
from navgym.slam.landmarks import LandmarkConfig, extract_landmarks, fit_circle
from navgym.slam.map_io import load_map, save_map
from navgym.slam.motion import MotionNoiseConfig, motion_jacobian, motion_model
from navgym.slam.types import Detection

__all__ = [
    "EKFSLAM",
    "Detection",
    "EKFConfig",
    "GridConfig",
    "LandmarkConfig",
    "MotionNoiseConfig",
    "OccupancyGrid",
    "UpdateStats",
    "extract_landmarks",
    "fit_circle",
    "load_map",
    "motion_jacobian",
    "motion_model",
    "save_map",
]
