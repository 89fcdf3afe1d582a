"""Kinematics of the active-vision head and the head_state_publisher node."""
