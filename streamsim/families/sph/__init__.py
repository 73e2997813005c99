"""Weakly compressible SPH on the neighbour grid (docs/SPH.md); the family is family.py."""
