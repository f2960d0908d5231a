"""The table-top scene as MJCF generated from `arm.LINKS` and `objects.OBJECTS` (no external assets).

World frame: the table top is the plane z = 0, the arm base stands at the origin, the workspace is
x in [0.28, 0.74], y in [-0.34, 0.34]. Every object has a free joint and a weld equality to the cup
(inactive at load); the suction cup is that weld, switched on by the control step. Objects not in an
episode are parked far off the table (`PARK`), where they never touch anything that matters.
"""

import dataclasses

import mujoco
import numpy as np

from envs.manip import arm, checks
from envs.manip.objects import DISTRACTOR, OBJECTS, ObjectSpec

WORKSPACE = ((0.28, 0.74), (-0.34, 0.34))  # (x range, y range) where objects are placed, metres
PARK_Y = 3.0  # parked objects sit in a row at y = PARK_Y + 0.3 i, out of reach and out of view
TIMESTEP = 0.01
ARM_KP, ARM_DAMPING, ARM_ARMATURE = 400.0, 40.0, 0.1
# MJX checks only the nearest MAX_GEOM_PAIRS pairs of each collision-function group (object-object
# pairs); pairs with the table plane are never culled, so every resting contact is kept.
MAX_GEOM_PAIRS = 12
# The arm's geoms (pedestal, links, suction cup) are in this geom group, which the critics' camera
# (`render.render`) does not draw: between skills the arm waits at its home pose above the workspace,
# where it hid 5.5% of the objects on the table from that camera at their centre pixel (the first two cpu
# shards, `experiments.probe_manip_camera`, session 29). Groups change no physics (collisions follow
# contype / conaffinity).
ROBOT_GROUP = 3


@dataclasses.dataclass(frozen=True)
class SceneConfig:
    """Static scene options (they change the compiled model): distractor objects and table colour."""

    table_rgba: tuple[float, float, float, float] = (0.62, 0.50, 0.38, 1.0)
    n_distractors: int = 0

    def __post_init__(self):
        checks.int_in("SceneConfig", "n_distractors", self.n_distractors, 0, 5)
        rgba = self.table_rgba
        if not isinstance(rgba, (tuple, list)) or len(rgba) != 4:
            raise ValueError(f"SceneConfig.table_rgba must be 4 numbers in [0, 1], got {rgba!r}")
        for v in rgba:
            checks.number_in("SceneConfig", "table_rgba", v, 0.0, 1.0)


def _fmt(v) -> str:
    return " ".join(f"{x:.6g}" for x in np.atleast_1d(v))


def _object_xml(spec: ObjectSpec, body: str, pos: tuple[float, float, float]) -> str:
    geom = f'type="{spec.shape}" size="{_fmt(spec.size)}" rgba="{_fmt(spec.rgba)}"'
    if spec.shape == "capsule":
        geom += ' quat="0.7071068 0 0.7071068 0"'  # lie along the body's x axis
    cond = ' condim="6" friction="1 0.02 0.002"' if spec.shape != "box" else ""
    return (
        f'<body name="{body}" pos="{_fmt(pos)}"><freejoint name="{body}_free"/>'
        f'<geom name="{body}" {geom} density="300" contype="1" conaffinity="1"{cond}/></body>'
    )


def _arm_xml() -> str:
    opened, closed = [], []
    for i, (name, offset, axis, rng) in enumerate(arm.LINKS):
        length = arm.LINKS[i + 1][1][2] if i + 1 < len(arm.LINKS) else arm.TCP_OFFSET[2] - 0.03
        radius = 0.045 if i < 4 else 0.035
        opened.append(
            f'<body name="{name}" pos="{_fmt(offset)}" gravcomp="1">'
            f'<joint name="{name}" axis="{_fmt(axis)}" range="{_fmt(rng)}"/>'
            f'<geom type="capsule" fromto="0 0 0 0 0 {length:.4g}" size="{radius}" rgba="0.85 0.85 0.88 1" '
            f'group="{ROBOT_GROUP}" contype="0" conaffinity="0" mass="1.0"/>'
        )
        closed.append("</body>")
    cup = (
        f'<body name="suction" pos="{_fmt(arm.TCP_OFFSET)}" gravcomp="1">'
        '<geom type="box" size="0.03 0.03 0.015" pos="0 0 -0.015" rgba="0.15 0.15 0.15 1" contype="0" '
        f'conaffinity="0" mass="0.1" group="{ROBOT_GROUP}"/><site name="tcp" pos="0 0 0" size="0.005"/></body>'
    )
    return "".join(opened) + cup + "".join(closed)


def mjcf(config: SceneConfig = SceneConfig()) -> str:
    """The scene's MJCF text."""
    bodies = [_object_xml(o, o.name, (0.0, PARK_Y + 0.3 * i, o.half_height)) for i, o in enumerate(OBJECTS)]
    for j in range(config.n_distractors):
        bodies.append(_object_xml(DISTRACTOR, f"distractor{j}", (0.0, -PARK_Y - 0.3 * j, DISTRACTOR.half_height)))
    welds = "".join(
        f'<weld name="grip_{o.name}" body1="suction" body2="{o.name}" active="false" solref="0.02 1"/>' for o in OBJECTS
    )
    actuators = "".join(
        f'<position name="{n}" joint="{n}" kp="{ARM_KP}" ctrlrange="{_fmt(r)}"/>' for n, _, _, r in arm.LINKS
    )
    joints = f'<joint damping="{ARM_DAMPING}" armature="{ARM_ARMATURE}"/>'
    return f"""<mujoco model="vfs_tabletop">
  <compiler angle="radian"/>
  <option timestep="{TIMESTEP}" iterations="4" ls_iterations="6" cone="pyramidal"/>
  <custom><numeric data="{MAX_GEOM_PAIRS}" name="max_geom_pairs"/></custom>
  <default>{joints}</default>
  <asset><material name="unused" rgba="1 1 1 1"/></asset>
  <worldbody>
    <light pos="0.5 0 2" dir="0 0 -1" directional="true"/>
    <geom name="table" type="plane" size="1.2 1.2 0.05" pos="0.5 0 0" rgba="{_fmt(config.table_rgba)}"
          contype="1" conaffinity="1"/>
    <camera name="overhead" pos="0.51 0 1.05" xyaxes="0 -1 0 1 0 0" fovy="42"/>
    <body name="pedestal" pos="0 0 0"><geom type="box" size="0.08 0.08 0.025" pos="0 0 0.025"
          rgba="0.3 0.3 0.3 1" contype="0" conaffinity="0" group="{ROBOT_GROUP}"/>
      {_arm_xml()}
    </body>
    {"".join(bodies)}
  </worldbody>
  <equality>{welds}</equality>
  <actuator>{actuators}</actuator>
</mujoco>"""


def build(config: SceneConfig = SceneConfig()) -> mujoco.MjModel:
    """Compile the scene into a C MuJoCo model."""
    return mujoco.MjModel.from_xml_string(mjcf(config))
