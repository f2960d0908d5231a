"""The skill networks' shared body: a value-iteration network over the maze's (x, y, dir) poses.

Why this shape (issue "Learned maze skills and critics"): while a walking skill runs, the grid does
not change, so the expensive part, reading the grid, is done once per execution. The network reads
the observation (MiniGrid's full image plus the carried object) and produces, per skill and per pose,
three probabilities: `achieved` (the skill's goal holds at that pose), `launch` (its final action
would succeed there) and `passable` (moving forward from that pose is possible). A fixed number of
value-iteration rounds over the maze's known motion (turn left, turn right, move forward when
passable) turns them into a value map V[x, y, dir] and the Q of every navigation action:

    V_0 = a + (1 - a) * gamma * l,    V_{i+1} = a + (1 - a) * gamma * max(l, Q_left, Q_right, Q_fwd)(V_i)

What is learned: the cell embeddings, a 3x3 convolution, the per-pose MLP (the three maps) and, for a
policy, its inverse temperature and the value-iteration discount. What is given: the motion model and
each skill's number of rounds (its tau; 0 for a skill that acts from where it stands). Everything is
convolutional, so one network serves every grid (batches pad to the largest grid with walls).
"""

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from envs.maze import constants as C

N_TYPES, N_STATES = 11, 3
NAV_ACTIONS = (C.LEFT, C.RIGHT, C.FORWARD)  # the order of the Q / logit axis


def agent_pose(image: jax.Array):
    """(x, y, dir) of the agent in one observation image (uint8[W, H, 3])."""
    is_agent = image[..., 0] == C.AGENT
    flat = jnp.argmax(is_agent.reshape(-1))
    x, y = flat // image.shape[1], flat % image.shape[1]
    return x.astype(jnp.int32), y.astype(jnp.int32), image[x, y, 2].astype(jnp.int32)


def blank_agent(image: jax.Array) -> jax.Array:
    """The image with the agent's cell read as empty (the image hides what lies under the agent)."""
    is_agent = (image[..., 0] == C.AGENT)[..., None]
    return jnp.where(is_agent, jnp.array([C.EMPTY, 0, 0], image.dtype), image)


def pad_grid(grid: jax.Array, size: int) -> jax.Array:
    """Pad the last-but-one two axes of a grid (or image) to size x size with walls (right and bottom)."""
    w, h = grid.shape[-3], grid.shape[-2]
    if w > size or h > size:
        raise ValueError(f"pad_grid: a {w}x{h} grid does not fit in {size}x{size}")
    wall = jnp.array([C.WALL, C.GREY, 0], grid.dtype)
    out = jnp.broadcast_to(wall, grid.shape[:-3] + (size, size, 3))
    return jax.lax.dynamic_update_slice(out, grid, (0,) * (grid.ndim - 3) + (0, 0, 0))


def shift_front(x: jax.Array) -> jax.Array:
    """[..., W, H, 4, F] from [..., W, H, F]: at pose (x, y, d), the value of the cell in front (x + dx_d,
    y + dy_d). Grids are walled, so the wrap-around of `roll` only touches poses inside walls."""
    return jnp.stack([jnp.roll(x, (-int(dx), -int(dy)), axis=(-3, -2)) for dx, dy in C.DIR_TO_VEC], axis=-2)


# Value iteration and reachability run direction-major ([..., 4, W, H]) inside: each move is then a shift of
# whole W x H planes (a turn swaps planes), not a strided shuffle of the 4-wide innermost axis. The same
# elementwise arithmetic in the same order, so the same values; 1.4x faster on the CPU (docs/BENCHMARKS.md).
def _dm(x):
    return jnp.moveaxis(x, -1, -3)


def _forward_dm(v):
    """[..., 4, W, H]: at pose (d, x, y), v at the pose one step forward, (d, x + dx_d, y + dy_d)."""
    return jnp.stack([jnp.roll(v[..., d, :, :], (-int(dx), -int(dy)), axis=(-2, -1))
                      for d, (dx, dy) in enumerate(C.DIR_TO_VEC)], axis=-3)


def value_iteration(a, l, p, gamma, rounds: int, limit=None, tol: float | None = None, blocked: str = "stay",
                    combine: str = "soft"):
    """(V[..., W, H, 4], Q[..., W, H, 4, 3]) after `rounds` rounds (see the module docstring); Q is over
    (left, right, forward) and is the value of taking that move and then acting optimally. `limit`
    (an int array broadcasting against V, each <= rounds) stops some maps earlier, e.g. one per skill head.
    `tol` (inference only: a `while_loop` has no reverse-mode gradient) stops as soon as no value moved by
    more than `tol` in a round: the later rounds could then change V by at most about tol / (1 - gamma)
    in total, and on small grids most of the tau rounds are skipped.
    `blocked` is what a forward move that fails is worth: "stay" (the pose's own value: a wasted step)
    or "zero". With exact (0 / 1) maps both give the same V, since bumping into a wall is never optimal;
    with soft maps "stay" lets a small passable probability be retried until it succeeds, so a leak of
    p through a wall is worth about gamma * p / (1 - gamma * (1 - p)) (0.5 for p = 0.01, gamma = 0.99),
    which a critic cannot afford and "zero" avoids.
    `combine` joins "achieved" with the rest: "soft" is a + (1 - a) * gamma * max(...) (the module
    docstring), "max" is max(a, gamma * max(...)). Equal on exact maps; with soft maps "soft" sums the
    small achieved probabilities along a path (tau poses of a = 0.004 are worth ~0.2), "max" keeps the
    largest one."""
    if blocked not in ("stay", "zero"):
        raise ValueError(f"value_iteration: blocked must be 'stay' or 'zero', got {blocked!r}")
    if combine not in ("soft", "max"):
        raise ValueError(f"value_iteration: combine must be 'soft' or 'max', got {combine!r}")
    a, l, p = _dm(a), _dm(l), _dm(p)
    if limit is not None:
        limit = jnp.asarray(limit)
        if limit.ndim >= 3:
            limit = _dm(limit)
        elif limit.ndim:
            raise ValueError(f"value_iteration: limit must be a scalar or broadcast as [..., W, H, 4], "
                             f"got {limit.shape}")
    join = (lambda x: a + (1 - a) * gamma * x) if combine == "soft" else (lambda x: jnp.maximum(a, gamma * x))

    def nav_q(v):  # (left, right, forward), direction-major
        fwd = p * _forward_dm(v) + ((1 - p) * v if blocked == "stay" else 0.0)
        return jnp.roll(v, 1, axis=-3), jnp.roll(v, -1, axis=-3), fwd

    def body(v, i):
        left, right, fwd = nav_q(v)
        new = join(jnp.maximum(l, jnp.maximum(jnp.maximum(left, right), fwd)))
        return (new if limit is None else jnp.where(i < limit, new, v)), None

    v = join(l)
    if rounds and tol is None:
        v, _ = jax.lax.scan(jax.checkpoint(body), v, jnp.arange(rounds))
    elif rounds:
        def step(c):
            v, i, _ = c
            new, _ = body(v, i)
            return new, i + 1, jnp.max(jnp.abs(new - v))

        v, _, _ = jax.lax.while_loop(lambda c: (c[1] < rounds) & (c[2] > tol), step,
                                     (v, jnp.int32(0), jnp.float32(jnp.inf)))
    return jnp.moveaxis(v, -3, -1), jnp.stack([jnp.moveaxis(q, -3, -1) for q in nav_q(v)], axis=-1)


def reach(p, pose, gamma, counts: tuple[int, ...], tol: float | None = None):
    """Discounted reachability from one pose: for each n in `counts` (ascending), D_n[W, H, 4], the best
    gamma ** moves * product of passable probabilities over paths of at most n moves from `pose` (x, y,
    dir). With V = max(a, gamma * max(l, Q)) read as a max-product path problem, the value at `pose` is
    max_q D_n(q) * max(a(q), gamma * l(q)) for every head with n rounds at once, so one map serves all the
    heads that share the passable map (`value_iteration(combine="max", blocked="zero")` computes the
    same number at every pose, per head). `tol` stops once no entry moved by more than it (no gradient)."""
    x, y, d = pose
    vecs = [(int(dx), int(dy)) for dx, dy in C.DIR_TO_VEC]
    p = _dm(p)

    def step(dm):  # direction-major
        moved = p * dm  # leaving each pose forward
        fwd = jnp.stack([jnp.roll(moved[..., k, :, :], vecs[k], axis=(-2, -1)) for k in range(4)], axis=-3)
        turn = jnp.maximum(jnp.roll(dm, 1, axis=-3), jnp.roll(dm, -1, axis=-3))
        return jnp.maximum(dm, gamma * jnp.maximum(fwd, turn))

    dm = jnp.zeros(p.shape, jnp.float32).at[d, x, y].set(1.0)
    out, done, delta = [], 0, jnp.float32(jnp.inf)
    for n in counts:
        if n > done and tol is None:
            dm = jax.lax.fori_loop(0, n - done, lambda _, m: step(m), dm)
        elif n > done:
            def body(c):
                m, i, _ = c
                new = step(m)
                return new, i + 1, jnp.max(jnp.abs(new - m))

            dm, _, delta = jax.lax.while_loop(lambda c: (c[1] < n - done) & (c[2] > tol), body,
                                              (dm, jnp.int32(0), delta))
        done = max(done, n)
        out.append(jnp.moveaxis(dm, -3, -1))
    return out


class Conv3x3(nn.Module):
    """A 3x3 "SAME" convolution over [..., W, H, C] (stride 1 or 2) written as nine shifted matrix
    products: the same parameters (`kernel` [3, 3, C, F], `bias` [F]) and outputs as
    `nn.Conv(F, (3, 3), strides, padding="SAME")` (tested). Why: on XLA:CPU (jax 0.10.2) a convolution's
    gradient inside `lax.scan`, where every training chunk runs, was 17x slower than outside it (3.9 s
    against 0.22 s on [256, 25, 25, 16], measured 2026-12-16); matrix products have no such slow path."""

    features: int
    strides: int = 1

    @nn.compact
    def __call__(self, x):
        k = self.param("kernel", nn.initializers.lecun_normal(), (3, 3, x.shape[-1], self.features))
        b = self.param("bias", nn.initializers.zeros, (self.features,))
        s = self.strides
        size = x.shape[-3:-1]
        out = [-(-n // s) for n in size]  # SAME: ceil(n / s)
        pads = [max((o - 1) * s + 3 - n, 0) for o, n in zip(out, size, strict=True)]
        pad = jnp.pad(x, [(0, 0)] * (x.ndim - 3) + [(q // 2, q - q // 2) for q in pads] + [(0, 0)])
        win = lambda i, j: pad[..., i:i + s * (out[0] - 1) + 1:s, j:j + s * (out[1] - 1) + 1:s, :]
        return sum(win(i, j) @ k[i, j] for i in range(3) for j in range(3)) + b


class PoseMaps(nn.Module):
    """Per-pose logits (achieved, launch, passable) for `n_heads` skill heads, or for one skill given by
    `skill` (an embedding of the skill id, when `n_cond` > 0). Input: a padded, agent-blanked image."""

    n_heads: int = 1
    n_cond: int = 0  # > 0: condition on a skill id in [0, n_cond) instead of one head per skill
    features: int = 16
    hidden: int = 32
    depth: int = 1  # hidden layers of the per-pose MLP
    shared_passable: bool = False  # one passable map for every head (motion does not depend on the skill)
    colour_match: bool = False  # each cell also embeds "same colour as the carried object" (a relation)

    @nn.compact
    def __call__(self, image, carrying, skill=None):
        f = self.features
        t, col, st = (image[..., i].astype(jnp.int32) for i in range(3))
        e = (nn.Embed(N_TYPES, f, name="type")(t) + nn.Embed(C.NUM_COLORS, f, name="colour")(col)
             + nn.Embed(N_STATES, f, name="state")(st))
        if self.colour_match:  # a key opens the door of its colour: without this bit every colour pair is a
            # conjunction the per-pose layer must learn from rare states (a locked door, nothing carried)
            same = (carrying[..., None, None, 0] != 0) & (col == carrying[..., None, None, 1].astype(jnp.int32))
            e = e + nn.Embed(2, f, name="match")(same.astype(jnp.int32))
        h = nn.relu(Conv3x3(f, name="conv")(e))
        h = jnp.concatenate([e, h], axis=-1)
        carry = (nn.Embed(N_TYPES, self.hidden, name="carry_type")(carrying[..., 0].astype(jnp.int32))
                 + nn.Embed(C.NUM_COLORS, self.hidden, name="carry_colour")(carrying[..., 1].astype(jnp.int32)))
        here = nn.Dense(self.hidden, name="here")(h)  # first layer, split: the pose's own cell ...
        front = shift_front(nn.Dense(self.hidden, use_bias=False, name="front")(h))  # ... and the cell it faces
        z = here[..., None, :] + front + carry[..., None, None, None, :]
        if self.n_cond:
            z = z + nn.Embed(self.n_cond, self.hidden, name="skill")(skill)[..., None, None, None, :]
        z = nn.relu(z)
        for i in range(self.depth - 1):
            z = nn.relu(nn.Dense(self.hidden, name=f"mid{i}")(z))
        # start with nothing achieved or launchable and every cell half passable
        k = self.n_heads
        if self.shared_passable:
            bias = lambda key, shape, dtype=jnp.float32: jnp.concatenate([jnp.full(2 * k, -4.0, dtype),
                                                                           jnp.zeros(1, dtype)])
            out = nn.Dense(2 * k + 1, name="out", bias_init=bias)(z)
            al = out[..., : 2 * k].reshape(out.shape[:-1] + (k, 2))
            pas = jnp.broadcast_to(out[..., 2 * k:, None], al.shape[:-1] + (1,))
            return jnp.concatenate([al, pas], axis=-1)  # [..., W, H, 4, heads, 3]
        bias = lambda key, shape, dtype=jnp.float32: jnp.tile(jnp.array([-4.0, -4.0, 0.0], dtype), k)
        out = nn.Dense(3 * k, name="out", bias_init=bias)(z)
        return out.reshape(out.shape[:-1] + (k, 3))  # [..., W, H, 4, heads, 3]


def pose_hidden(module: PoseMaps, params, image, carrying, skill=None) -> jax.Array:
    """float32[W, H, 4, hidden]: `module`'s per-pose hidden layer (after its last ReLU) for one
    observation, computed from lookup tables where its input is discrete: every cell is one of
    N_TYPES x colours x N_STATES (x 2 colour-match) codes, so the embedding, its 3x3 convolution and the
    embedding's share of the first dense layer are tables over codes (each entry the same dot product the
    module computes for a cell of that code), gathered per cell. The module's numbers up to float
    rounding (tested), in ~2/3 of its time on the CPU (docs/BENCHMARKS.md); inference only."""
    pr = params["params"]
    f, nc = module.features, C.NUM_COLORS
    t, col, st = (image[..., i].astype(jnp.int32) for i in range(3))
    tt, cc, ss = (x.ravel() for x in np.meshgrid(np.arange(N_TYPES), np.arange(nc), np.arange(N_STATES), indexing="ij"))
    table = pr["type"]["embedding"][tt] + pr["colour"]["embedding"][cc] + pr["state"]["embedding"][ss]
    code = (t * nc + col) * N_STATES + st
    if module.colour_match:
        same = (carrying[0] != 0) & (col == carrying[1].astype(jnp.int32))
        code = code * 2 + same.astype(jnp.int32)
        table = (table[:, None, :] + pr["match"]["embedding"][None]).reshape(-1, f)
    table = jnp.concatenate([table, jnp.zeros((1, f), table.dtype)])  # the last code: the conv's zero padding
    w, h = code.shape
    padded = jnp.pad(code, 1, constant_values=table.shape[0] - 1)
    conv = jnp.einsum("nf,ijfg->ijng", table, pr["conv"]["kernel"])  # [3, 3, codes, F]
    r = nn.relu(sum(conv[i, j][padded[i:i + w, j:j + h]] for i in range(3) for j in range(3)) + pr["conv"]["bias"])
    wh, wf = pr["here"]["kernel"], pr["front"]["kernel"]  # rows: the embedding's F, then the conv's F
    both = (table @ jnp.concatenate([wh[:f], wf[:f]], axis=1))[code] + r @ jnp.concatenate([wh[f:], wf[f:]], axis=1)
    here, front = both[..., :module.hidden] + pr["here"]["bias"], shift_front(both[..., module.hidden:])
    carry = pr["carry_type"]["embedding"][carrying[0]] + pr["carry_colour"]["embedding"][carrying[1]]
    z = here[..., None, :] + front + carry
    if module.n_cond:
        z = z + pr["skill"]["embedding"][skill]
    z = nn.relu(z)
    for i in range(module.depth - 1):
        z = nn.relu(z @ pr[f"mid{i}"]["kernel"] + pr[f"mid{i}"]["bias"])
    return z


def pose_out(params, z: jax.Array, cols) -> jax.Array:
    """`PoseMaps`' output layer for the columns `cols` only (of its flat 3k, or 2k + 1 with a shared
    passable map, outputs): z [..., hidden] -> [..., len(cols)]."""
    out = params["params"]["out"]
    cols = np.asarray(cols)
    return z @ out["kernel"][:, cols] + out["bias"][cols]


class PerSkillMaps(nn.Module):
    """`n_heads` independent `PoseMaps` of one head each (no shared weights), stacked on the head axis:
    the per-skill alternative to one network with a head per skill. Output [..., W, H, 4, n_heads, 3]."""

    n_heads: int
    features: int = 16
    hidden: int = 32
    colour_match: bool = False

    @nn.compact
    def __call__(self, image, carrying):
        stack = nn.vmap(PoseMaps, variable_axes={"params": 0}, split_rngs={"params": True}, in_axes=None,
                        out_axes=0, axis_size=self.n_heads)
        out = stack(n_heads=1, features=self.features, hidden=self.hidden, shared_passable=True,
                    colour_match=self.colour_match, name="heads")(image, carrying)  # [k, ..., W, H, 4, 1, 3]
        return jnp.moveaxis(out[..., 0, :], 0, -2)


class MLP(nn.Module):
    """Fully connected ReLU layers, then a linear output layer of `out` units."""

    hidden: tuple[int, ...]
    out: int

    @nn.compact
    def __call__(self, x):
        for h in self.hidden:
            x = nn.relu(nn.Dense(h)(x))
        return nn.Dense(self.out)(x)
