"""The free-particle family: independent particles (emitters, local forces, boundaries)."""
