"""Path following (pure numpy): regulated pure pursuit producing TurtleBot3-feasible (v, omega)."""

from navgym.control.pure_pursuit import (
    ControlCommand,
    PurePursuit,
    PurePursuitConfig,
    lookahead_point,
    project_onto_path,
    pursuit_curvature,
    remaining_length,
)

__all__ = [
    "ControlCommand",
    "PurePursuit",
    "PurePursuitConfig",
    "lookahead_point",
    "project_onto_path",
    "pursuit_curvature",
    "remaining_length",
]
