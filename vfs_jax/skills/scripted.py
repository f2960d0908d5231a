"""A scripted high-level policy over the oracle VFS: the sufficiency check of the skill library.

It reads only Z(s) (the exact skill values; V(Pickup(key)) = 1 or V(Drop(key)) > 0 says a key is carried)
and picks the first rule that applies: pick up the ball; once the ball is reachable drop a carried key,
then go to the ball; go to the goal; unlock; open; while the ball is out of reach fetch the key; else go
to the nearest openable door. A skill counts as applicable when 0 < V < 1 (runnable, not already achieved).
`experiments/oracle_ceiling.py` runs it on every maze task.
"""

import jax
import jax.numpy as jnp

from vfs_jax.skills.library import Skill, index


def scripted_choice(z: jax.Array, library: tuple[Skill, ...], lo: float = 0.0, hi: float = 1.0) -> jax.Array:
    """The skill id the script picks from the value vector `z` (float32[k]) alone. `lo` / `hi` are the
    three-way thresholds, scalars or one per skill (exact values: 0 and 1; learned critics: the
    thresholds fitted on training states, `LearnedSkills.thresholds`)."""
    i = lambda name: index(library, name)
    lo, hi = (jnp.broadcast_to(jnp.asarray(t, z.dtype), z.shape) for t in (lo, hi))
    can = lambda name: (z[i(name)] > lo[i(name)]) & (z[i(name)] < hi[i(name)])  # runnable, not already achieved
    # the key is in hand: Pickup(key) has succeeded, or Drop(key) can run (two readings of one fact, so one
    # critic's doubt, e.g. a learned Pickup(key) at 0.96 when the key is carried, does not stall the script)
    carrying_key = (z[i("Pickup(key)")] >= hi[i("Pickup(key)")]) | can("Drop(key)")
    ball_seen = z[i("GoTo(ball)")] > lo[i("GoTo(ball)")]  # reachable, or already faced
    rules = [
        (can("Pickup(ball)"), i("Pickup(ball)")),
        (ball_seen & carrying_key & can("Drop(key)"), i("Drop(key)")),
        (can("GoTo(ball)"), i("GoTo(ball)")),
        (can("GoTo(goal)"), i("GoTo(goal)")),
        (can("UnlockDoor"), i("UnlockDoor")),
        (can("OpenDoor"), i("OpenDoor")),
        (~ball_seen & ~carrying_key & can("Pickup(key)"), i("Pickup(key)")),
        (~ball_seen & ~carrying_key & can("GoTo(key)"), i("GoTo(key)")),
    ]
    choice = jnp.int32(i("GoTo(door)"))
    for cond, skill in reversed(rules):
        choice = jnp.where(cond, skill, choice)
    return choice
