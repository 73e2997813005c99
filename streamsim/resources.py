"""Where the OpenCL kernels and bundled scenes live.

They are the top-level ``kernels/`` and ``scenes/`` folders of the checkout,
read in place: streamsim is installed editable (``pip install -e .``, as the
README says), so nothing is copied and an edited kernel is picked up at once.
"""
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
KERNEL_DIR = ROOT / "kernels"
SCENE_DIR = ROOT / "scenes"
