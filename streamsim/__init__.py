"""streamsim: particle simulation in the GPU stream model, on OpenCL (PoCL by default)."""
from streamsim.core.scene import Scene, load_scene, scene_from_dict
from streamsim.core.simulation import Simulation
from streamsim.errors import DeviceError, NumericalError, SceneError, StreamsimError

__all__ = ["Simulation", "Scene", "load_scene", "scene_from_dict", "StreamsimError",
           "SceneError", "DeviceError", "NumericalError"]
__version__ = "0.1.0"
