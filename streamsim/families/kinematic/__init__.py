"""The kinematic family."""
