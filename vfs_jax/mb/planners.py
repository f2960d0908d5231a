"""Planners over discrete skill sequences, one jitted function each: random shooting, CEM, MPPI, beam search.

A plan scores K candidate sequences of H skills by rolling a one-step model (`vfs_jax.mb.model`) out
from x0 and measuring `score(x_H, x_goal)` (paper App. A.2: random shooting, K = 50, H = 7 on O5 and 15
on O10, cost ||Z_H - Z_g||^2). Skills are drawn from a categorical over the `valid` ones. CEM and MPPI
refine that categorical for `iterations` rounds (CEM: towards the elite sequences' skill counts; MPPI:
towards the candidates weighted by exp(-cost / lambda)), so they spend `iterations` x K model rollouts.
The first skill of the best sequence seen is returned (MPC executes it and re-plans). With the paper's
final-state cost every sequence that ends at the goal ties, detours included, so MPC can dither; the cost
"sum" (the score summed along the sequence) prefers reaching the goal early and staying there.
"beam" is not sampled: it keeps the `beam` best partial sequences, extends each by every valid skill and keeps the
best `beam` again, H times (beam x skills x H model calls; an ablation beside the paper's sampling planners).
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

from vfs_jax import checks

KINDS = ("random", "cem", "mppi", "beam")
COSTS = ("final", "min", "sum")


@dataclass(frozen=True)
class PlannerConfig:
    kind: str = "random"
    candidates: int = 50  # K (paper)
    horizon: int = 7  # H (paper: 7 on O5, 15 on O10)
    iterations: int = 1  # rounds of K candidates (random shooting uses 1)
    elites: int = 5  # CEM: the best sequences refit to
    temperature: float = 0.1  # MPPI: lambda, as a fraction of the round's cost range
    smoothing: float = 0.7  # CEM/MPPI: weight of the refit distribution against the previous one
    cost: str = "final"  # "final": score x_H (paper); "min": the best along the way; "sum": summed along the way
    beam: int = 4  # beam search: the partial sequences kept at each step

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"PlannerConfig.kind must be one of {KINDS}, got {self.kind!r}")
        if self.cost not in COSTS:
            raise ValueError(f"PlannerConfig.cost must be one of {COSTS}, got {self.cost!r}")
        checks.positive_ints(self, "candidates", "horizon", "iterations", "elites", "beam")
        if self.elites > self.candidates:
            raise ValueError(f"PlannerConfig.elites ({self.elites}) must be <= candidates ({self.candidates})")
        if not self.temperature > 0 or not 0 < self.smoothing <= 1:
            raise ValueError("PlannerConfig.temperature must be > 0 and smoothing in (0, 1], "
                             f"got {self.temperature}, {self.smoothing}")


@struct.dataclass
class PlanInfo:
    skill: jax.Array  # int32: the first skill of the best sequence
    sequence: jax.Array  # int32[H]: the best sequence seen
    cost: jax.Array  # f32: its cost
    candidates: jax.Array  # int32[K, H]: the last round's candidates
    costs: jax.Array  # f32[K]: their costs


def squared_distance(x, goal):
    """||x - goal||^2 over all but the leading axis of x (the paper's cost)."""
    d = (x - goal[None]) ** 2
    return d.reshape(d.shape[0], -1).sum(-1)


def rollout_costs(model, score, cfg: PlannerConfig, params, x0, goal, seqs):
    """f32[K]: the cost of each candidate sequence int32[K, H] rolled out from x0."""
    x = jnp.broadcast_to(x0, (seqs.shape[0],) + x0.shape)

    def body(x, o):
        x = model(params, x, o)
        return x, score(x, goal)

    x, along = jax.lax.scan(body, x, seqs.T)
    return {"final": lambda: along[-1], "min": lambda: along.min(0), "sum": lambda: along.sum(0)}[cfg.cost]()


def make_plan(cfg: PlannerConfig, model, score=squared_distance):
    """plan(params, key, x0, goal, valid bool[n_skills]) -> PlanInfo, pure and jittable (vmap it over
    episodes). `model(params, x[K, ...], o[K]) -> x'`; `score(x[K, ...], goal) -> f32[K]` (lower is better)."""

    if cfg.kind == "beam":
        return _beam_plan(cfg, model, score)

    def plan(params, key, x0, goal, valid):
        n = valid.shape[0]
        valid = valid | ~valid.any()  # nothing valid: sample all (each skill is then a no-op)
        base = jnp.where(valid, 0.0, -jnp.inf)
        logits = jnp.broadcast_to(base, (cfg.horizon, n))

        def round_(carry, k):
            logits, best_seq, best_cost = carry
            seqs = jax.random.categorical(k, logits, shape=(cfg.candidates, cfg.horizon)).astype(jnp.int32)
            costs = rollout_costs(model, score, cfg, params, x0, goal, seqs)
            i = jnp.argmin(costs)
            better = costs[i] < best_cost
            best_seq = jnp.where(better, seqs[i], best_seq)
            best_cost = jnp.where(better, costs[i], best_cost)
            if cfg.kind == "cem":
                w = jnp.zeros(cfg.candidates).at[jnp.argsort(costs)[: cfg.elites]].set(1.0 / cfg.elites)
            else:  # mppi (random shooting never refits)
                span = jnp.maximum(costs.max() - costs.min(), 1e-9)
                w = jax.nn.softmax(-(costs - costs.min()) / (cfg.temperature * span))
            freq = jnp.einsum("k,khn->hn", w, jax.nn.one_hot(seqs, n))
            probs = (1 - cfg.smoothing) * jax.nn.softmax(logits, -1) + cfg.smoothing * freq
            logits = jnp.where(valid, jnp.log(probs + 1e-6), -jnp.inf)
            return (logits, best_seq, best_cost), (seqs, costs)

        rounds = 1 if cfg.kind == "random" else cfg.iterations
        init = (logits, jnp.zeros(cfg.horizon, jnp.int32), jnp.float32(jnp.inf))
        (_, seq, cost), (seqs, costs) = jax.lax.scan(round_, init, jax.random.split(key, rounds))
        return PlanInfo(seq[0], seq, cost, seqs[-1], costs[-1])

    return plan


def _beam_plan(cfg: PlannerConfig, model, score):
    """Beam search over skill sequences: `PlanInfo` like the sampling planners (`candidates`: the final beam)."""
    b, h = cfg.beam, cfg.horizon

    def plan(params, key, x0, goal, valid):
        del key  # deterministic
        n = valid.shape[0]
        valid = valid | ~valid.any()
        x = jnp.broadcast_to(x0, (b,) + x0.shape)
        live = jnp.arange(b) == 0  # one root: its copies start out of the beam
        acc = jnp.full(b, {"final": 0.0, "min": jnp.inf, "sum": 0.0}[cfg.cost])

        def step(carry, t):
            x, acc, live, seqs = carry
            xs = model(params, jnp.repeat(x, n, 0), jnp.tile(jnp.arange(n, dtype=jnp.int32), b))  # [b * n, ...]
            s = score(xs, goal).reshape(b, n)
            a = acc[:, None]
            new = {"final": s, "min": jnp.minimum(a, s), "sum": a + s}[cfg.cost]
            new = jnp.where(valid[None] & live[:, None], new, jnp.inf).reshape(-1)
            _, top = jax.lax.top_k(-new, b)
            seqs = seqs[top // n].at[:, t].set((top % n).astype(jnp.int32))
            return (xs[top], new[top], jnp.isfinite(new[top]), seqs), None

        (_, costs, _, seqs), _ = jax.lax.scan(step, (x, acc, live, jnp.zeros((b, h), jnp.int32)), jnp.arange(h))
        i = jnp.argmin(costs)
        return PlanInfo(seqs[i, 0], seqs[i], costs[i], seqs, costs)

    return plan
