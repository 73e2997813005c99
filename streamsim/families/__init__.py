"""Physics families: each turns its scenes into a plan for the one engine (see base.py)."""
