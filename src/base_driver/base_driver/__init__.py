"""Differential-drive base driver: goals and cmd_vel to wheels; odometry."""
