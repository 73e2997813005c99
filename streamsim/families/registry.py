"""The registry of physics families (the interface: base.py).

The registry is this explicit tuple, not import side effects. A scene belongs
to the family whose marker table it has (``[nbody]``, ``[sph]``,
``[kinematic]``); a scene with none of them is made of independent particles.
"""
from __future__ import annotations

from streamsim.errors import SceneError
from streamsim.families.base import Cadence, Family, Table
from streamsim.families.kinematic.family import KINEMATIC
from streamsim.families.nbody.family import NBODY
from streamsim.families.particles.family import PARTICLES
from streamsim.families.sph.family import SPH

FAMILIES: tuple[Family, ...] = (PARTICLES, NBODY, SPH, KINEMATIC)


def family_named(name: str) -> Family:
    for f in FAMILIES:
        if f.name == name:
            return f
    raise KeyError(f"no family {name!r}; families: {', '.join(f.name for f in FAMILIES)}")


def family_for_tables(data: dict) -> Family:
    """The family of a scene given as a dict of its tables (SceneError if it has the
    marker tables of two families, or a family's table without its marker)."""
    marked = [f for f in FAMILIES if f.marker is not None and f.marker in data]
    if len(marked) > 1:
        raise SceneError(f"{marked[1].marker}: a scene belongs to one family; this one has "
                         + " and ".join(f"[{f.marker}]" for f in marked))
    family = marked[0] if marked else PARTICLES
    own = {t.name for t in family.tables}
    for other in FAMILIES:
        for t in other.tables:
            if t.name in data and t.name not in own:
                raise SceneError(f"{t.name}: belongs to {other.name} scenes (with an "
                                 f"[{other.marker}] table)")
    return family


def family_of(scene) -> Family:
    return family_named(scene.family)


__all__ = ["FAMILIES", "Cadence", "Family", "Table", "family_named", "family_for_tables",
           "family_of"]
