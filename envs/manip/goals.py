"""Near-relations and semantic goals: what "A near B" means, goals as sets of relations, a goal sampler.

Near (the paper's "less than 5 cm apart"), made precise: the gap between the two objects' footprint
circles in the table plane -- `|xy_A - xy_B| - r_A - r_B`, with r the radius of the smallest circle about
the object's centre holding its top view -- is below `NEAR` metres, and both objects are on the table.
The gap is exact for spheres and a lower bound on the true surface distance for boxes and capsules.
A goal is a boolean matrix `must[i, j]` of required near-relations over the ten task objects.
"""

import jax
import jax.numpy as jnp
import numpy as np

from envs.manip.objects import OBJECTS, RADII

NEAR = 0.05
N = len(OBJECTS)
GOAL_KINDS = ("around", "two_groups", "pairs")


def gaps(xy: jax.Array) -> jax.Array:
    """f32[N, N] footprint gaps between the task objects at xy [N, 2] (the diagonal is +inf)."""
    d = jnp.linalg.norm(xy[:, None] - xy[None], axis=-1) - RADII[:, None] - RADII[None]
    return jnp.where(jnp.eye(N, dtype=bool), jnp.inf, d)


def near_matrix(xy: jax.Array, present: jax.Array) -> jax.Array:
    """bool[N, N]: i near j (symmetric, both present)."""
    return (gaps(xy) < NEAR) & present[:, None] & present[None]


def satisfied(must: jax.Array, xy: jax.Array, present: jax.Array) -> jax.Array:
    """True when every required relation holds (a goal naming an absent object is never satisfied)."""
    return jnp.all(~must | near_matrix(xy, present))


def around(center: jax.Array, present: jax.Array) -> jax.Array:
    """"Everything around X": every other present object near `center`."""
    row = present & (jnp.arange(N) != center) & present[center]
    must = jnp.zeros((N, N), bool).at[center].set(row)
    return must | must.T


def groups(assign: jax.Array, present: jax.Array) -> jax.Array:
    """Objects in a group form a chain of near-relations (member k near member k+1, by index order).

    `assign[i]` is object i's group id (-1 for none). A chain, not a clique, keeps the goal reachable
    for groups of any size on a table top (a clique of 5 objects cannot all be within 5 cm of each other).
    """
    idx = jnp.arange(N)
    member = present & (assign >= 0)

    def next_in_group(i):
        later = member & (assign == assign[i]) & (idx > i)
        return jnp.where(later.any(), jnp.argmax(later), -1)

    nxt = jax.vmap(next_in_group)(idx)
    must = (nxt[:, None] == idx[None]) & member[:, None] & (nxt[:, None] >= 0)
    return must | must.T


def sample_goal(key: jax.Array, present: jax.Array) -> tuple[jax.Array, jax.Array]:
    """A random semantic goal over the present objects: (kind index into GOAL_KINDS, must[N, N]).

    around: all near a random present object; two_groups: a random split into two chains; pairs:
    present objects paired off in a random order, each pair near.
    """
    k_kind, k_perm, k_split = jax.random.split(key, 3)
    kind = jax.random.randint(k_kind, (), 0, len(GOAL_KINDS))
    order = jax.random.permutation(k_perm, N)
    order = order[jnp.argsort(~present[order], stable=True)]  # present objects first, in random order
    rank = jnp.zeros(N, jnp.int32).at[order].set(jnp.arange(N))
    center = order[0]
    n_present = present.sum()
    split = jax.random.randint(k_split, (), 1, jnp.maximum(n_present, 2))
    two = jnp.where(rank < split, 0, 1)
    pair = jnp.where((rank | 1) < n_present, rank // 2, -1)  # ranks 2k, 2k+1 pair up if both are present
    must = jax.lax.switch(
        kind, [lambda: around(center, present), lambda: groups(two, present), lambda: groups(pair, present)]
    )
    return kind, must


def describe(kind: int, must: np.ndarray) -> str:
    """A readable goal text, e.g. "two_groups: bowl~cup, apple~can~plate"."""
    must = np.asarray(must)
    pairs = [f"{OBJECTS[i].name}~{OBJECTS[j].name}" for i, j in zip(*np.nonzero(np.triu(must)), strict=False)]
    return f"{GOAL_KINDS[int(kind)]}: {', '.join(pairs)}"
