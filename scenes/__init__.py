"""Bundled scenes; installed as the package data ``streamsim.scenes``."""
