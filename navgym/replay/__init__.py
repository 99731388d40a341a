"""Recorded robot logs into one typed :class:`RobotLog` (laser geometry like ``sensor_msgs/LaserScan``,
scans with the odometry pose at each scan): rosbag2 / ROS 1 bags (``read_rosbag``, the ``ros`` extra),
CARMEN, and the Mines and CMU Wean logs. Pure numpy apart from the bag reader's ``rosbags``."""

from navgym.replay.logs import LogScan, RobotLog, read_carmen, read_cmu_wean, read_log, read_mines

__all__ = ["LogScan", "RobotLog", "read_carmen", "read_cmu_wean", "read_log", "read_mines"]
