"""Recorded robot logs: readers for the classic 2D-SLAM log formats into one typed :class:`RobotLog`
(laser geometry like ``sensor_msgs/LaserScan``, scans with the odometry pose at each scan). Pure numpy."""

from navgym.replay.logs import LogScan, RobotLog, read_carmen, read_cmu_wean, read_log, read_mines

__all__ = ["LogScan", "RobotLog", "read_carmen", "read_cmu_wean", "read_log", "read_mines"]
