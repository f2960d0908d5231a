"""The maze skill library: a tuple of `Skill` values (paper App. A.1: 13 skills, tau = 50).

A skill is what it achieves (success predicate), when it can run (initiation), a policy (oracle or
learned, see `executor.Policy`), a critic and its horizon tau. The predicates are generic over a
skill's `kind` and object type, so the library is plain data a user can replace or extend.

Definitions (all on MiniGrid's dynamics; "front" is the cell the agent faces):
- GoTo(x), x in {key, ball, box}: succeeds facing an x from the adjacent cell.
- GoTo(door): the nearest reachable door the agent can open, i.e. closed, or locked with the carried
  key's colour. Changed from "any door that is not open" because the sufficiency check showed a GoTo
  that keeps choosing a locked door the agent cannot open stalls KeyCorridor.
- GoTo(goal): succeeds standing on the goal (which ends MultiRoom). Changed from "facing the goal"
  because no skill in the paper's list steps onto it, so MultiRoom could not be finished.
- GoTo paths only through passable cells (empty, floor, open doors); never over goal or lava unless
  the goal is the target; it does not toggle doors.
- Pickup(x): front is an x and nothing is carried; one step. Succeeds when x is carried.
- Drop(x): x is carried; turns or walks to the nearest pose facing an empty cell that touches no door
  (and not standing in a doorway), then drops. Succeeds when x lies in front and nothing is carried.
  (Navigating is needed because after UnlockDoor the agent faces the open door and could never drop
  the key; the door rule because a key dropped just inside a doorway walls the room off.)
- OpenDoor: front is a closed door; UnlockDoor: front is a locked door and the carried key has its
  colour. One toggle each; both succeed when the door in front is open.
"""

from dataclasses import dataclass

from envs.maze import constants as C

KINDS = ("goto", "pickup", "drop", "open", "unlock")
TAU = 50
GAMMA = 0.99  # gamma_s of the exact oracle values V*(s) = gamma_s ** n


@dataclass(frozen=True)
class Skill:
    name: str
    kind: str
    obj: int  # MiniGrid object type the skill is about (door for open/unlock)
    tau: int = TAU

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"Skill.kind must be one of {KINDS}, got {self.kind!r}")
        if self.obj not in (C.DOOR, C.KEY, C.BALL, C.BOX, C.GOAL):
            raise ValueError(f"Skill.obj must be a door, key, ball, box or goal type index, got {self.obj}")
        if self.tau < 1:
            raise ValueError(f"Skill.tau must be >= 1, got {self.tau}")

    @property
    def navigates(self) -> bool:
        """Whether the skill walks before its final action (GoTo, Drop) or acts from where it stands."""
        return self.kind in ("goto", "drop")


def default_library(tau: int = TAU) -> tuple[Skill, ...]:
    """The paper's 13 maze skills, in a fixed order (the order of the VFS coordinates)."""
    names = {C.DOOR: "door", C.KEY: "key", C.BOX: "box", C.BALL: "ball", C.GOAL: "goal"}
    goto = [Skill(f"GoTo({names[o]})", "goto", o, tau) for o in (C.DOOR, C.KEY, C.BOX, C.BALL, C.GOAL)]
    pick = [Skill(f"Pickup({names[o]})", "pickup", o, tau) for o in (C.KEY, C.BOX, C.BALL)]
    drop = [Skill(f"Drop({names[o]})", "drop", o, tau) for o in (C.KEY, C.BOX, C.BALL)]
    return (*goto, *pick, *drop, Skill("OpenDoor", "open", C.DOOR, tau), Skill("UnlockDoor", "unlock", C.DOOR, tau))


def index(library: tuple[Skill, ...], name: str) -> int:
    """The position of the skill called `name`; ValueError lists the names otherwise."""
    names = [s.name for s in library]
    if name not in names:
        raise ValueError(f"no skill {name!r}; the library has {names}")
    return names.index(name)


def available(library: tuple[Skill, ...], objects) -> tuple[bool, ...]:
    """Which skills a task offers: those whose object its generator can place (`Env.objects`), and
    UnlockDoor only where a key can be placed (it needs the door's key in hand). The paper's zero-shot
    protocol (§5.2) ignores the others ("the skills available in MultiRoom are a subset of those in
    KeyCorridor, we ignore any invalid actions"; App. A.1: "the skills corresponding to the key and
    unlocking are not valid in MultiRoom")."""
    objects = set(int(o) for o in objects)
    return tuple(int(s.obj) in objects and (s.kind != "unlock" or C.KEY in objects) for s in library)
