"""Finds the target in both images and triangulates it."""
