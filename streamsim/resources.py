"""Where the OpenCL kernels and the bundled scenes live: package data.

The repository keeps them at its top level (``kernels/``, ``scenes/``);
pyproject.toml maps those folders onto the packages ``streamsim.kernels`` and
``streamsim.scenes``, so an editable install reads the checkout in place (an
edited kernel is picked up at once) and a wheel carries them inside the
package. Either way they are found through ``importlib.resources``, from any
working directory.
"""
from __future__ import annotations

from importlib.resources import files
from pathlib import Path

KERNEL_DIR = Path(str(files("streamsim.kernels")))
SCENE_DIR = Path(str(files("streamsim.scenes")))
SWEEP_DIR = SCENE_DIR / "sweeps"      # bundled sweep files (not scenes: bundled_scenes skips them)

# kernels/<family>/<pass>.cl: one folder per family, every folder on the include path
KERNEL_FOLDERS = tuple(sorted(p for p in KERNEL_DIR.iterdir() if p.is_dir()
                              and not p.name.startswith(("_", "."))))
KERNEL_FILES = {p.stem: p for folder in KERNEL_FOLDERS for p in sorted(folder.glob("*.cl"))}
HEADER_FILES = {p.name: p for folder in KERNEL_FOLDERS for p in sorted(folder.glob("*.h"))}


def kernel_source(name: str) -> Path:
    """The file of pass ``name`` (``kernels/<family>/<name>.cl``)."""
    try:
        return KERNEL_FILES[name]
    except KeyError:
        raise KeyError(f"no kernel file {name}.cl under {KERNEL_DIR}") from None


def bundled_scenes() -> list[Path]:
    """The bundled scene files, sorted by name."""
    return sorted(SCENE_DIR.glob("*.toml"))


def bundled_sweeps() -> list[Path]:
    """The bundled sweep files (scenes/sweeps/), sorted by name."""
    return sorted(SWEEP_DIR.glob("*.toml"))
