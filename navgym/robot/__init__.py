"""The robot as every caller sees it: :class:`Twist` commands, :class:`SensorFrame` readings, the
:class:`RobotBackend` protocol (sim, kinematic fake, real TurtleBot3, recorded logs), and the sensor
and odometry error models the simulators draw from. Pure numpy."""

from navgym.robot.backend import RobotBackend, SensorFrame, Twist

__all__ = ["RobotBackend", "SensorFrame", "Twist"]
