"""Desired eye, head and base pose; stepper and base commands."""
