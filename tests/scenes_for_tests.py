"""Small scene dictionaries the core tests share (parametrized, not copied)."""
import copy

BASE = {
    "description": "test scene",
    "seed": 5,
    "particles": {"count": 1000, "layout": "random_box", "min": [-1, 0.1, -1], "max": [1, 2, 1],
                  "velocity_spread": 1.0},
    "time": {"dt": 0.005, "steps": 10},
}

FEATURES = {
    "gravity": {"forces": [{"type": "gravity", "g": [0.0, -9.81, 0.0]}]},
    "drag": {"forces": [{"type": "gravity"}, {"type": "linear_drag", "k": 0.3},
                        {"type": "quadratic_drag", "k": 0.2}]},
    "attractors": {"forces": [{"type": "attractor", "position": [0.3, 1.0, 0.0], "strength": 2.0,
                               "softening": 0.2},
                              {"type": "vortex", "strength": 0.5, "core": 0.3}]},
    "spring": {"forces": [{"type": "spring", "anchor": [0.2, 1.0, -0.1], "k": 4.0},
                          {"type": "spring", "anchor": [0.0, 0.5, 0.3], "k": 2.5}]},
    "boundaries": {"forces": [{"type": "gravity"}],
                   "boundaries": [{"type": "plane", "normal": [0, 1, 0], "restitution": 0.5,
                                   "friction": 0.1},
                                  {"type": "sphere", "center": [0, 0.8, 0], "radius": 0.4},
                                  {"type": "sphere", "center": [0, 1, 0], "radius": 2.5,
                                   "inside": True},
                                  {"type": "box", "min": [-1.2, -0.1, -1.2], "max": [1.2, 2.2, 1.2]}]},
    "emitter": {"forces": [{"type": "gravity"}, {"type": "linear_drag", "k": 0.1}],
                "boundaries": [{"type": "plane"}],
                "particles": {"count": 1000},
                "emitter": {"shape": "disc", "radius": 0.2, "cone_angle": 20, "speed": [2, 3],
                            "lifetime": [0.02, 0.04], "center": [0, 0.5, 0]}},
}
SHAPES = ("point", "disc", "box", "sphere")


def scene_dict(features=("gravity",), integrator="symplectic_euler", **top):
    d = copy.deepcopy(BASE)
    for f in features:
        for key, value in copy.deepcopy(FEATURES[f]).items():
            if isinstance(value, list):
                d[key] = d.get(key, []) + value
            elif isinstance(value, dict):
                d[key] = {**d.get(key, {}), **value}
    if "emitter" in features:
        d["particles"] = {"count": d["particles"]["count"]}
    d["integrator"] = integrator
    d.update(top)
    return d
