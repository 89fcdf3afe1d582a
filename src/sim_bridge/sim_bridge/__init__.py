"""PyBullet stand-in for the robot: cameras, steppers, wheels, scenarios."""
