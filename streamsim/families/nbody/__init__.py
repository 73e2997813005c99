"""The nbody family."""
