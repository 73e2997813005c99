"""Physics families: each turns its scenes into a plan for the one engine.

``base.py`` is the interface, ``registry.py`` the explicit list; one folder per
family (particles, nbody, sph, kinematic) holds its tables, plan, passes and
numpy reference.
"""
