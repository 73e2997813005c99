"""Passes: one kernel each, with declared reads and writes (see base.py)."""
from .base import Pass, StepUniforms  # noqa: F401
