"""Weakly compressible SPH on the neighbour grid (docs/SPH.md)."""
from .config import SPHConfig, SPHParameters
from .setup import SceneParticles, build_particles
from .simulation import SPHSimulation, run_scene
from .surge import write_surge_front

__all__ = ["SPHConfig", "SPHParameters", "SPHSimulation", "SceneParticles", "build_particles",
           "write_surge_front", "run_scene"]
