"""Learned critics: V_o(s) for every skill of the library from the observation, an `Embed` (paper §3-4).

One network (`vfs_jax.nets.PoseMaps`, one head per skill) predicts, per pose, whether each skill's goal
holds (`achieved`), whether its final action would succeed (`launch`) and whether a forward move is
possible; value iteration with the skill's tau rounds (0 for a skill that acts from where it stands)
gives V_o = gamma ** n, read at the agent's pose. Trained by policy evaluation of each skill's own
deterministic policy (`vfs_jax.rl.policy_eval`), so the targets are exact returns.

The passable map is one for all heads (`shared_passable`): every walking skill moves by the same rules,
so the heads whose goals are rare in the data (GoTo(goal)) learn the motion from the frequent ones.
Only the walking heads run value iteration; the others are V = max(a, gamma * l). The critics use
`value_iteration(combine="max", blocked="zero")`, equal to the policies' reading on exact maps: with
soft maps the policies' "a + (1 - a) ..." sums small achieved probabilities along a path, and MultiRoom's
large empty outside gave the GoTo(goal) head a flat V of ~0.18 everywhere (the mean return) instead
of learning where the goal is.

`passable="given"` (an option, measured in the README) replaces the learned passable map by the motion
rule itself, read off the observed cells (`given_passable`: the walking skills' own rule,
`skills.oracle.nav_passable`, of the cell each pose faces), as the turn / forward motion already is.
Soft passable probabilities compound along a walk (0.99 ** 20 = 0.82), which is where the learned map's
long-walk error comes from; the achieved and launch maps stay learned either way.
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from envs.maze import constants as C
from vfs_jax.chunks import chunked
from vfs_jax.nets import (
    PerSkillMaps,
    PoseMaps,
    agent_pose,
    blank_agent,
    pose_hidden,
    pose_out,
    reach,
    shift_front,
    value_iteration,
)
from vfs_jax.repr.base import over_leading, zero_loss
from vfs_jax.skills.library import GAMMA, Skill, default_library
from vfs_jax.skills.oracle import library_arrays, nav_passable
from vfs_jax.vfs import SkillObs

PASSABLE = ("learned", "given")
ACHIEVED = ("start", "any")


def given_passable(image: jax.Array) -> jax.Array:
    """float32[W, H, 4]: 1 where a forward move from the pose is possible for a walking skill (the cell
    it faces is passable, never the goal or lava), from one observation image (the agent's cell read as
    empty)."""
    ok = nav_passable(blank_agent(image)).astype(jnp.float32)
    return shift_front(ok[..., None])[..., 0]


def thresholds(gamma: float, tau: int) -> tuple[float, float]:
    """(lo, hi) of the three-way reading of a value: achieved (V >= hi), runnable (lo < V < hi), not
    runnable (V <= lo). Midpoints between the exact values' classes: 1 vs gamma, gamma ** tau vs 0."""
    return gamma ** tau / 2, (1 + gamma) / 2


def classify(v, lo, hi):
    """int: 2 achieved, 1 runnable, 0 not runnable (`lo` / `hi` scalars or one per skill)."""
    return jnp.where(v >= hi, 2, jnp.where(v > lo, 1, 0))


def best_split(v, y, default: float, min_count: int) -> float:
    """The cut between values of negatives (y False) and positives (y True) with the fewest errors, at
    the midpoint of sorted values (the middle one of ties); `default` if a side has < min_count."""
    if y.sum() < min_count or (~y).sum() < min_count:
        return default
    order = np.argsort(v)
    vs, ys = v[order], y[order]
    err = np.concatenate([[0], np.cumsum(ys)]) + ((~ys).sum() - np.concatenate([[0], np.cumsum(~ys)]))
    cuts = np.concatenate([[vs[0] - 1e-6], (vs[1:] + vs[:-1]) / 2, [vs[-1] + 1e-6]])
    best = np.flatnonzero(err == err.min())
    return float(cuts[best[len(best) // 2]])


def fit_thresholds(v_hat, labels, default: tuple[float, float], min_count: int = 10):
    """Per-skill (lo, hi), each float32[k], fitted to `v_hat` [n, k] against `labels` [n, k] (2 / 1 / 0,
    e.g. `classify` of the training returns): `hi` splits achieved from runnable, `lo` runnable from
    not runnable, each with the fewest errors between the two classes it separates. A skill that is never
    runnable in the training states (not once; Drop(ball) in the maze tasks: the ball is never carried) but
    both achieved and not runnable (>= `min_count` each) gets one cut between those two, lo = hi, so the
    reading never says runnable (before session 19 it kept the default hi, 0.995, and read values of 0.99 that were
    achieved as runnable). Any other split with fewer than `min_count` examples on a side, or an inverted
    pair, keeps `default`."""
    v_hat, labels = np.asarray(v_hat, np.float64), np.asarray(labels)
    lo, hi = np.empty(v_hat.shape[1]), np.empty(v_hat.shape[1])
    for j in range(v_hat.shape[1]):
        v, c = v_hat[:, j], labels[:, j]
        if not (c == 1).any() and (c == 2).sum() >= min_count and (c == 0).sum() >= min_count:
            ends = c != 1
            lo[j] = hi[j] = best_split(v[ends], c[ends] == 2, default[1], min_count)
            continue
        up, down = c >= 1, c <= 1
        hi[j] = best_split(v[up], c[up] == 2, default[1], min_count)
        lo[j] = best_split(v[down], c[down] == 1, default[0], min_count)
        if lo[j] >= hi[j]:
            lo[j], hi[j] = default
    return lo.astype(np.float32), hi.astype(np.float32)


@dataclass(frozen=True)
class LearnedCritics:
    """Critics for every skill of `library` as an `Embed` over `SkillObs` (any leading dims, any grid)."""

    library: tuple[Skill, ...] = default_library()
    gamma: float = GAMMA
    features: int = 16
    hidden: int = 32
    shared_passable: bool = True
    tol: float | None = 1e-5  # Z(s) stops value iteration once converged (None: tau rounds, differentiable)
    passable: str = "learned"  # or "given": the motion rule read off the observation (module docstring)
    achieved: str = "start"  # where a skill with a final action counts as already achieved ("any": every pose)
    colour_match: bool = True  # cells embed "same colour as the carried object" (`PoseMaps.colour_match`; session 18)
    per_skill: bool = False  # one independent network per skill (`nets.PerSkillMaps`) instead of one with k heads

    def __post_init__(self):
        if self.passable not in PASSABLE:
            raise ValueError(f"LearnedCritics.passable must be one of {PASSABLE}, got {self.passable!r}")
        if self.achieved not in ACHIEVED:
            raise ValueError(f"LearnedCritics.achieved must be one of {ACHIEVED}, got {self.achieved!r}")
        if self.per_skill and self.passable != "given":  # per-skill nets have no passable map to share
            raise ValueError(f"LearnedCritics.per_skill needs passable='given', got {self.passable!r}")

    @property
    def start_only(self) -> np.ndarray:
        """bool[k]: heads whose `achieved` counts at the agent's own pose only. A skill with a final action
        (Drop) ends by acting, never by walking into its goal (it carries the object while it walks), so a
        reachable pose where its goal would hold is worth nothing to it; the oracle reads its goal at the
        start state only. GoTo's goal is its arrival, reachable by walking. `achieved="any"` (the critics
        before session 12) lets every head's achieved count at every reachable pose."""
        final = library_arrays(self.library)["final"] >= 0
        return final if self.achieved == "start" else np.zeros_like(final)

    @property
    def dim(self) -> int:
        return len(self.library)

    @property
    def module(self) -> PoseMaps | PerSkillMaps:
        if self.per_skill:
            return PerSkillMaps(n_heads=self.dim, features=self.features, hidden=self.hidden,
                                colour_match=self.colour_match)
        return PoseMaps(n_heads=self.dim, features=self.features, hidden=self.hidden,
                        shared_passable=self.shared_passable, colour_match=self.colour_match)

    @property
    def rounds(self) -> np.ndarray:
        """Value-iteration rounds per skill: tau minus its final action for walking skills, 0 otherwise."""
        p = library_arrays(self.library)
        return np.where(p["navigates"], p["tau"] - (p["final"] >= 0), 0).astype(np.int32)

    @property
    def thresholds(self) -> tuple[float, float]:
        return thresholds(self.gamma, int(max(s.tau for s in self.library)))

    def init(self, key: jax.Array):
        img = jnp.zeros((7, 7, 3), jnp.uint8).at[..., 0].set(C.EMPTY)
        return self.module.init(key, img, jnp.zeros(2, jnp.uint8))

    def logits(self, params, obs: SkillObs) -> jax.Array:
        """float32[W, H, 4, k, 3]: the per-pose (achieved, launch, passable) logits of one observation."""
        return self.module.apply(params, blank_agent(obs.image), obs.carrying)

    def value_maps(self, params, obs: SkillObs, with_logits: bool = False, tol: float | None = None):
        """float32[W, H, 4, k]: every skill's value at every pose of one observation (and, with
        `with_logits`, the per-pose (achieved, launch, passable) logits [W, H, 4, k, 3]). `tol` ends
        value iteration once converged (`nets.value_iteration`; no gradient)."""
        logit = self.logits(params, obs)
        a, l, p = (jax.nn.sigmoid(jnp.moveaxis(logit[..., i], -1, 0)) for i in range(3))  # [k, W, H, 4]
        if self.passable == "given":
            p = jnp.broadcast_to(given_passable(obs.image), p.shape)
        rounds = self.rounds
        walk = np.flatnonzero(rounds > 0)
        v = jnp.maximum(a, self.gamma * l)  # skills that act from where they stand
        if len(walk):
            limit = jnp.asarray(rounds[walk])[:, None, None, None]
            start = jnp.asarray(self.start_only[walk])[:, None, None, None]
            vw, _ = value_iteration(jnp.where(start, 0.0, a[walk]), l[walk], p[walk], self.gamma, int(rounds.max()),
                                    limit, tol, blocked="zero", combine="max")
            v = v.at[walk].set(jnp.where(start, jnp.maximum(a[walk], vw), vw))
        v = jnp.moveaxis(v, 0, -1)
        return (v, logit) if with_logits else v

    def at_agent(self, params, obs: SkillObs, with_logits: bool = False, tol="default", fast: bool = False):
        """float32[k]: every skill's value at the agent's pose of one observation, from one forward
        reachability map of the agent (`nets.reach`) instead of a value map per head: the same values as
        `value_maps` read at the agent (tested), about k_walking times cheaper. `with_logits` adds the
        per-pose logits; `tol` defaults to the critics' (None for a gradient). `fast` (what `__call__`
        uses) computes the same values up to float rounding without the full output layer (`_z_fast`)."""
        tol = self.tol if tol == "default" else tol
        if not self.shared_passable:
            x, y, d = agent_pose(obs.image)
            v, logit = self.value_maps(params, obs, True, tol=tol)
            return (v[x, y, d], logit) if with_logits else v[x, y, d]
        pose = agent_pose(obs.image)
        if not (with_logits or self.per_skill or not fast):
            return self._z_fast(params, obs, pose, tol)
        start = jnp.asarray(self.start_only)
        logit = self.logits(params, obs)
        sig = jax.nn.sigmoid(logit[..., :2])  # (achieved, launch); the passable logit only where it is read
        goal = jnp.maximum(jnp.where(start, 0.0, sig[..., 0]), self.gamma * sig[..., 1])  # [W, H, 4, k]
        here = sig[pose[0], pose[1], pose[2], :, 0]
        rounds = self.rounds
        counts = tuple(sorted({int(r) for r in rounds}))
        maps = reach(self._passable(obs, logit), pose, self.gamma, counts, tol)
        per = jnp.stack([(m[..., None] * goal).max(axis=(0, 1, 2)) for m in maps])  # [len(counts), k]
        which = jnp.asarray([counts.index(int(r)) for r in rounds])
        v = per[which, jnp.arange(len(rounds))]
        v = jnp.where(start, jnp.maximum(here, v), v)
        return (v, logit) if with_logits else v

    def _z_fast(self, params, obs: SkillObs, pose, tol):
        """`at_agent`'s values without the full output layer (inference): the per-pose hidden layer from
        lookup tables (`nets.pose_hidden`), then at every pose only the columns a walking head reads there
        (launch, achieved where it may walk into its goal, passable when learned); a head that acts where it
        stands (0 rounds: its reachability is the agent's pose alone) and every head's achieved-at-start are
        read at the agent's pose only. Each head's max runs over its own rounds' map only. For the library:
        13 of 27 columns per pose, 8 head maxima instead of 3 x 13."""
        k, start, rounds, g = self.dim, self.start_only, self.rounds, self.gamma
        z = pose_hidden(self.module, params, blank_agent(obs.image), obs.carrying)
        walk = np.flatnonzero(rounds > 0)
        walk_in = [i for i, j in enumerate(walk) if not start[j]]  # positions in `walk` whose goal is walked into
        stand = np.flatnonzero(rounds == 0)
        cols = ([2 * j + 1 for j in walk] + [2 * walk[i] for i in walk_in]
                + ([2 * k] if self.passable == "learned" else []))
        sig = jax.nn.sigmoid(pose_out(params, z, cols))
        goal = g * sig[..., :len(walk)]
        if walk_in:
            goal = goal.at[..., walk_in].set(jnp.maximum(sig[..., len(walk):len(walk) + len(walk_in)],
                                                         goal[..., walk_in]))
        at = jax.nn.sigmoid(pose_out(params, z[pose[0], pose[1], pose[2]],
                                     [2 * j for j in range(k)] + [2 * j + 1 for j in stand]))
        here, launch_here = at[:k], at[k:]
        v = jnp.zeros(k, jnp.float32)
        if len(stand):
            v = v.at[stand].set(jnp.maximum(jnp.where(jnp.asarray(start[stand]), 0.0, here[stand]), g * launch_here))
        if len(walk):
            passable = given_passable(obs.image) if self.passable == "given" else sig[..., -1]
            counts = tuple(sorted({int(rounds[j]) for j in walk}))
            for n, m in zip(counts, reach(passable, pose, g, counts, tol), strict=True):
                pos = [i for i, j in enumerate(walk) if rounds[j] == n]
                v = v.at[walk[pos]].set((m[..., None] * goal[..., pos]).max(axis=(0, 1, 2)))
        return jnp.where(jnp.asarray(start), jnp.maximum(here, v), v)

    def _passable(self, obs: SkillObs, logit) -> jax.Array:
        """float32[W, H, 4]: the passable map the reachability reads: the given rule, or the shared learned
        map, the sigmoid of the logits `logit` [W, H, 4, k, 3]."""
        return given_passable(obs.image) if self.passable == "given" else jax.nn.sigmoid(logit[..., 0, 2])

    def reach_maps(self, params, obs: SkillObs) -> jax.Array:
        """float32[W, H, 4, k], without gradient: each head's discounted reachability from the agent's pose
        within its rounds (`nets.reach` over the passable map `at_agent` reads), i.e. where an execution
        from this state could have gone. Needs `shared_passable`."""
        if not self.shared_passable:
            raise ValueError("LearnedCritics.reach_maps needs shared_passable=True")
        p = self._passable(obs, None if self.passable == "given" else self.logits(params, obs))
        counts = tuple(sorted({int(r) for r in self.rounds}))
        maps = reach(jax.lax.stop_gradient(p), agent_pose(obs.image), self.gamma, counts, None)
        return jnp.stack([maps[counts.index(int(r))] for r in self.rounds], axis=-1)

    def _one(self, params, obs: SkillObs) -> jax.Array:
        return self.at_agent(params, obs, fast=True)

    def __call__(self, params, obs: SkillObs, chunk: int | None = None) -> jax.Array:
        """float32[..., k]: Z(s) of one observation or a batch. With the early stop (`tol` set: inference,
        no reverse-mode gradient) a batch, or a `vmap` over single observations, runs `chunk` states at a
        time (`vfs_jax.chunks`; None: the backend's default, 0: one wide vmap); the values do not depend
        on it. `tol=None` keeps the plain vmap, which `jax.grad` goes through."""
        one = self._one if self.tol is None else chunked(self._one, chunk)
        return over_leading(lambda o: one(params, o), obs, 3, lambda o: o.image)

    aux_loss = staticmethod(zero_loss)
