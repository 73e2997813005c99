"""streamsim: particle simulation in the GPU stream model, on OpenCL (PoCL by default)."""
from streamsim.core.scene import Scene, load_scene, scene_from_dict
from streamsim.core.simulation import Simulation
from streamsim.errors import DeviceError, NumericalError, SceneError, StreamsimError
from streamsim.sweeps import sweep

__all__ = ["DeviceError", "NumericalError", "Scene", "SceneError", "Simulation",
           "StreamsimError", "load_scene", "scene_from_dict", "sweep"]
__version__ = "0.1.0"
