"""Types passed between landmark extraction and the filter."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Detection:
    """One landmark observation in the robot (base_footprint) frame.

    ``z`` = (range [m], bearing [rad]) to the landmark centre, the measurement of eq. 3.23; ``R`` its
    2x2 covariance. ``radius_m`` and ``point_count`` describe the fitted circle (diagnostics).
    """

    z: FloatArray
    R: FloatArray
    radius_m: float = float("nan")
    point_count: int = 0
    residual_m: float = float("nan")

    def __post_init__(self) -> None:
        z = np.asarray(self.z, dtype=np.float64)
        r = np.asarray(self.R, dtype=np.float64)
        if z.shape != (2,) or not np.all(np.isfinite(z)) or z[0] <= 0:
            raise ValueError(f"z must be a finite (range > 0, bearing), got {self.z!r}")
        if r.shape != (2, 2) or not np.all(np.isfinite(r)):
            raise ValueError(f"R must be a finite 2x2 matrix, got {self.R!r}")
        object.__setattr__(self, "z", z)
        object.__setattr__(self, "R", r)
