"""Batch runs: the runner behind `streamsim run`, its output files and progress."""
