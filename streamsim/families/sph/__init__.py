"""Weakly compressible SPH on the neighbour grid (docs/SPH.md)."""
from streamsim.families.sph.config import SPHConfig, SPHParameters
from streamsim.families.sph.setup import SceneParticles, build_particles
from streamsim.families.sph.simulation import SPHSimulation, run_scene
from streamsim.families.sph.surge import write_surge_front

__all__ = ["SPHConfig", "SPHParameters", "SPHSimulation", "SceneParticles", "build_particles",
           "write_surge_front", "run_scene"]
