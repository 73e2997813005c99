"""Where the OpenCL kernels and bundled scenes live.

In a source checkout (and an editable install) they are the top-level
``kernels/`` and ``scenes/`` folders; nothing is copied.
"""
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
KERNEL_DIR = ROOT / "kernels"
SCENE_DIR = ROOT / "scenes"
