"""The ten graspable objects (and optional distractors): one primitive geom each, distinct shape, size, colour.

Only sphere, capsule and box geoms: MJX 3.17 has collision functions for every pair of them (not for
box-cylinder or box-ellipsoid) and `mjx.ray` casts against all three, so the JAX camera sees them.
Capsules lie on their side (a capsule standing up rests on one point and tips over).
"""

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class ObjectSpec:
    """One object. `size` is MJCF's geom size; `radius` and `half_height` are derived from it."""

    name: str
    shape: str  # "box" | "sphere" | "capsule" (capsules lie along the body's x axis)
    size: tuple[float, ...]
    rgba: tuple[float, float, float, float]

    @property
    def radius(self) -> float:
        """Radius of the footprint: the smallest circle about the centre that holds the object's top view."""
        if self.shape == "box":
            return float(np.hypot(self.size[0], self.size[1]))
        if self.shape == "sphere":
            return float(self.size[0])
        return float(self.size[0] + self.size[1])

    @property
    def half_height(self) -> float:
        """Half the object's height when resting upright: its centre's height above the table."""
        return float(self.size[2] if self.shape == "box" else self.size[0])


OBJECTS: tuple[ObjectSpec, ...] = (
    ObjectSpec("bowl", "box", (0.050, 0.050, 0.025), (0.10, 0.65, 0.65, 1)),
    ObjectSpec("cup", "box", (0.032, 0.032, 0.048), (0.15, 0.30, 0.90, 1)),
    ObjectSpec("bottle", "box", (0.025, 0.025, 0.085), (0.10, 0.60, 0.20, 1)),
    ObjectSpec("apple", "sphere", (0.035,), (0.85, 0.10, 0.10, 1)),
    ObjectSpec("sponge", "box", (0.045, 0.030, 0.018), (0.95, 0.45, 0.70, 1)),
    ObjectSpec("can", "capsule", (0.030, 0.025), (0.70, 0.70, 0.75, 1)),
    ObjectSpec("block", "box", (0.025, 0.025, 0.025), (1.00, 0.55, 0.05, 1)),
    ObjectSpec("banana", "capsule", (0.018, 0.050), (1.00, 0.90, 0.10, 1)),
    ObjectSpec("plate", "box", (0.055, 0.055, 0.007), (0.97, 0.97, 0.97, 1)),
    ObjectSpec("box", "box", (0.045, 0.035, 0.040), (0.55, 0.35, 0.15, 1)),
)
NAMES: tuple[str, ...] = tuple(o.name for o in OBJECTS)

DISTRACTOR = ObjectSpec("distractor", "box", (0.02, 0.02, 0.02), (0.35, 0.35, 0.35, 1))
RADII = np.array([o.radius for o in OBJECTS], np.float32)  # footprint radii of the task objects


def scene_objects(n_distractors: int) -> tuple[ObjectSpec, ...]:
    """The scene's object bodies in order: the ten task objects, then the distractors."""
    return OBJECTS + (DISTRACTOR,) * n_distractors


def object_index(name: str) -> int:
    """Index of an object by name; a clear error for an unknown one."""
    if name not in NAMES:
        raise ValueError(f"unknown object {name!r}; allowed: {', '.join(NAMES)}")
    return NAMES.index(name)
