"""The engine every family shares: scene schema, state, passes, plan, Simulation, device, build."""
