"""streamsim: particle simulation in the GPU stream model, on OpenCL (PoCL by default)."""
from .engine import Simulation
from .errors import DeviceError, NumericalError, SceneError, StreamsimError
from .scene import Scene, load_scene, scene_from_dict

__all__ = ["Simulation", "Scene", "load_scene", "scene_from_dict", "StreamsimError",
           "SceneError", "DeviceError", "NumericalError"]
__version__ = "0.1.0"
