"""Passes: one kernel each, with declared reads and writes (see base.py)."""
from streamsim.core.passes.base import Pass, StepUniforms  # noqa: F401
