"""Policy evaluation of every skill: the critics regress on the exact returns of the skills' own policies.

Each skill's policy is deterministic (greedy learned GoTo, oracle Pickup / Drop / Open / Unlock), so one
execution from s gives its return exactly: gamma ** n for success after n low-level steps, 1 when the
goal already holds, 0 when the skill fails or cannot run. Monte-Carlo regression on these targets is
then exact supervision (TD(lambda) would only add bootstrapping bias here). `CriticTrainer` follows the
PureJaxRL shape: `init(key, starts) -> CriticState`, `chunk(state) -> (state, metrics)`.
"""

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import optax
from flax import struct

from envs.maze import constants as C
from vfs_jax import checks, shard
from vfs_jax.nets import agent_pose
from vfs_jax.repr.critics import LearnedCritics
from vfs_jax.rl import guard
from vfs_jax.skills.executor import execute
from vfs_jax.skills.oracle import analyse, library_arrays
from vfs_jax.skills.starts import DYNAMICS, Starts, StartSampler
from vfs_jax.vfs import skill_obs


def skill_groups(policy, ids, grouped: bool = True) -> list[tuple[tuple[int, ...], object]]:
    """[(ids, policy)]: the skills of `ids` that one vmapped execution serves (a traced skill id, so one
    while loop is compiled per group rather than per skill), each with the policy that runs them. A policy
    may say which of its skills share a program (`policy.groups()`, e.g. the oracle's all, a learned
    policy's GoTo skills and its given ones); without it, or with `grouped=False`, every skill runs alone
    with a concrete id."""
    groups = getattr(policy, "groups", None) if grouped else None
    if groups is None:
        return [((i,), policy) for i in ids]
    out = [(tuple(i for i in ids if i in g), p) for g, p in groups()]
    missing = set(ids) - {i for g, _ in out for i in g}
    if missing:
        raise ValueError(f"skill_groups: the policy's groups omit skill ids {sorted(missing)}")
    return [(g, p) for g, p in out if g]


def skill_returns(states, policy, library, gamma, trace: bool = False, poses: bool = False, skills=None,
                  grouped: bool = True):
    """(returns, steps, success), each [n, k]: every skill executed from every state of a batch (the
    episode budget reset, so only tau limits a skill). `trace=True` adds the executions' per-step
    records, each [n, k, tau] (`execute(..., trace=True)`) and `already` [n, k]; `poses=True` (without
    trace) adds int32[n, k, 3], the agent's final (x, y, dir). `skills`: only these skill ids (k of
    them, in this order; default all of the library's). `grouped=False` runs every skill alone with a
    concrete id (`skill_groups`; the same results, one program per skill)."""
    ids = tuple(range(len(library))) if skills is None else tuple(int(i) for i in skills)
    mode = "scan" if trace else "while"
    groups = skill_groups(policy, ids, grouped)
    cols = {}
    for g, pol in groups:
        one = lambda s, i, pol=pol: execute(DYNAMICS, s.replace(step_count=jnp.int32(0)), i, pol, library, mode, trace)
        if len(g) == 1:  # a concrete id: a mixed policy traces only that skill's branch
            outs = [jax.vmap(lambda s, i=g[0]: one(s, i))(states)]
        else:
            both = jax.vmap(lambda i: jax.vmap(lambda s: one(s, i))(states))(jnp.asarray(g, jnp.int32))
            outs = [jax.tree.map(lambda x, j=j: x[j], both) for j in range(len(g))]
        cols.update(zip(g, outs, strict=True))
    rets, steps, succ, recs, already, final = [], [], [], [], [], []
    for i in ids:
        res, rec = cols[i] if trace else (cols[i], None)
        g = jnp.where(res.ran, jnp.float32(gamma) ** res.steps.astype(jnp.float32), 1.0)
        rets.append(jnp.where(res.success, g, 0.0))
        steps.append(res.steps)
        succ.append(res.success & res.ran)
        already.append(res.success & ~res.ran)
        recs.append(rec)
        final.append(jnp.concatenate([res.state.agent_pos.astype(jnp.int32),
                                      res.state.agent_dir.astype(jnp.int32)[:, None]], -1))
    out = jnp.stack(rets, -1), jnp.stack(steps, -1), jnp.stack(succ, -1)
    if not trace:
        return (*out, jnp.stack(final, 1)) if poses else out
    rec = jax.tree.map(lambda *xs: jnp.stack(xs, 1), *recs)
    return (*out, {**rec, "already": jnp.stack(already, -1)})


def model_loss(logit, rec, navigates):
    """Auxiliary losses on the critics' per-pose logits [n, W, H, 4, k, 3] from the executions' own steps:
    `achieved` at the start pose (the goal already held) and after every move (class-balanced: a success
    is one pose in many), `launch` where the skill's final action was taken (and 0 along a walking skill's
    path, which an optimal walk never passes through), `passable` after every forward move."""
    n, k, tau = rec["alive"].shape
    b = jnp.arange(n)[:, None, None]
    j = jnp.arange(k)[None, :, None]
    at = lambda pos, d, c: logit[b, pos[..., 0], pos[..., 1], d, j, c]
    bce = lambda x, y: optax.sigmoid_binary_cross_entropy(x, y.astype(jnp.float32))
    act = rec["action"]
    is_nav = (act == C.LEFT) | (act == C.RIGHT) | (act == C.FORWARD)
    # achieved: at the start pose (step 0's pose), and after each move (a move changes only the pose, so
    # the start state's map still describes it; a pickup, drop or toggle changes the grid or the hand)
    alive = (rec["alive"] & is_nav).astype(jnp.float32)
    e_after = bce(at(rec["pos2"], rec["dir2"], 0), rec["success"])
    e_start = bce(at(rec["pos"][:, :, :1], rec["dir"][:, :, :1], 0)[..., 0], rec["already"])
    pos_w = alive * rec["success"]
    neg_w = alive - pos_w
    n_pos = pos_w.sum() + rec["already"].sum()
    ach = ((pos_w * e_after).sum() + (rec["already"] * e_start).sum()) / jnp.maximum(n_pos, 1)
    ach = ach + ((neg_w * e_after).sum() + ((~rec["already"]) * e_start).sum()) / jnp.maximum(
        neg_w.sum() + (~rec["already"]).sum(), 1)
    alive = rec["alive"].astype(jnp.float32)
    final = alive * ((act == C.PICKUP) | (act == C.DROP) | (act == C.TOGGLE))
    walked = alive * jnp.asarray(navigates)[None, :, None] * is_nav
    e_l = bce(at(rec["pos"], rec["dir"], 1), final * rec["success"])
    lw = final + walked
    launch = (lw * e_l).sum() / jnp.maximum(lw.sum(), 1)
    fwd = alive * (act == C.FORWARD)
    moved = jnp.any(rec["pos2"] != rec["pos"], -1)
    passable = (fwd * bce(at(rec["pos"], rec["dir"], 2), moved)).sum() / jnp.maximum(fwd.sum(), 1)
    return ach + launch + passable


def end_poses(final, library):
    """(x, y) [n, k] of the pose a successful walk ends its skill from: the final pose, or one step back
    for a skill whose final action is a forward move onto its target (GoTo(goal)); `final` [n, k, 3]
    is `skill_returns(..., poses=True)`'s (x, y, dir)."""
    fin = jnp.asarray(library_arrays(library)["final"])
    vec = jnp.asarray(C.DIR_TO_VEC, jnp.int32)[final[..., 2]]
    back = fin == C.FORWARD
    return final[..., 0] - jnp.where(back, vec[..., 0], 0), final[..., 1] - jnp.where(back, vec[..., 1], 0)


def exact_labels(states, library):
    """int32[n, k]: the oracle's three-way label, 2 achieved / 1 runnable / 0 not runnable."""
    done, can, _ = jax.vmap(lambda s: analyse(s, library))(states)
    return jnp.where(done, 2, jnp.where(can, 1, 0)).astype(jnp.int32)


NEGATIVE_NORMS = ("pooled", "per_skill")


@dataclass(frozen=True)
class CriticConfig:
    batch: int = 32
    updates_per_chunk: int = 50
    lr: float = 1e-3
    max_grad_norm: float = 1.0
    refresh_every: int = 4
    aux_coef: float = 0.0  # > 0 adds the model losses on the executions' steps (measured worse early: see docs)
    achieved_coef: float = 1.0  # weight of the map losses from the executions' outcomes (CriticTrainer.loss)
    negative_coef: float = 0.0  # > 0: `negative_loss`, where a return of 0 rules out every reachable pose
    negative_norm: str = "pooled"  # its mean over all (state, skill) pairs, or "per_skill": each skill's own mean

    def __post_init__(self):
        checks.positive_ints(self, "batch", "updates_per_chunk", "refresh_every")
        if self.lr <= 0:
            raise ValueError(f"CriticConfig.lr must be > 0, got {self.lr}")
        for name in ("aux_coef", "achieved_coef", "negative_coef"):
            if getattr(self, name) < 0:
                raise ValueError(f"CriticConfig.{name} must be >= 0, got {getattr(self, name)}")
        if self.negative_norm not in NEGATIVE_NORMS:
            raise ValueError(f"CriticConfig.negative_norm must be one of {NEGATIVE_NORMS}, got {self.negative_norm!r}")


@struct.dataclass
class CriticState:
    params: dict
    opt_state: optax.OptState
    policy_params: object  # the skills' policy params (`Policy.with_params`), () for the oracle
    starts: Starts
    key: jax.Array
    updates: jax.Array
    nan_step: jax.Array


@dataclass(frozen=True)
class CriticTrainer:
    cfg: CriticConfig
    critics: LearnedCritics
    policy: object  # the skills' `Policy`; its params travel in `CriticState.policy_params`
    sampler: StartSampler
    mesh: object = None  # a `vfs_jax.shard.mesh`: each update's states (and their executions) split over "envs"

    def _policy(self, params):
        bind = getattr(self.policy, "with_params", None)
        return bind(params) if bind else self.policy

    def _tx(self):
        return optax.chain(optax.clip_by_global_norm(self.cfg.max_grad_norm), optax.adam(self.cfg.lr))

    def init(self, key, starts: Starts, policy_params=()) -> CriticState:
        k_net, key = jax.random.split(key)
        params = self.critics.init(k_net)
        return CriticState(params, self._tx().init(params), policy_params, starts, key, jnp.int32(0), jnp.int32(-1))

    def map_loss(self, logit, start, target, success, final):
        """BCE of the per-pose maps where one execution tells their value exactly:
        - at the start pose, `achieved` = (return == 1) for every skill, and `launch` = (return == gamma)
          for skills with a final action (it succeeds from there in one step);
        - where a successful walk ended, `achieved` (skills without a final action) or `launch` at the
          pose the final action was taken from (one step back for a final forward move onto the goal).
        With gamma near 1, "achieved" (1) and "one step away" (gamma) differ by less than a regression's
        error; and a skill whose goal is never at the start pose (GoTo(goal)) gets no other signal for
        where its launch poses are, since value iteration's max sends the value gradient elsewhere."""
        lib = library_arrays(self.critics.library)
        has_final = jnp.asarray(lib["final"] >= 0)
        k = has_final.shape[0]
        b, j = jnp.arange(target.shape[0])[:, None], jnp.arange(k)[None, :]
        x, y, d = (jnp.broadcast_to(t[:, None], target.shape) for t in start)
        bce = lambda z, t: optax.sigmoid_binary_cross_entropy(z, t.astype(jnp.float32))
        ach = bce(logit[b, x, y, d, j, 0], target >= 1.0).mean()
        one = jnp.abs(target - self.critics.gamma) < 1e-6
        lau = (bce(logit[b, x, y, d, j, 1], one) * has_final).sum() / (has_final.sum() * target.shape[0])
        if final is None:  # no final poses (traced executions): the start-pose terms only
            return ach + lau
        fx, fy = end_poses(final, self.critics.library)
        walked = (success & (target < 1.0) & jnp.asarray(lib["navigates"])).astype(jnp.float32)
        end = bce(logit[b, fx, fy, final[..., 2], j, jnp.where(has_final, 1, 0)], jnp.ones_like(walked))
        end = (end * walked).sum() / jnp.maximum(walked.sum(), 1.0)
        return ach + lau + end

    @staticmethod
    def negative_loss(logit, reach_w, target, has_final, per_skill: bool = False):
        """BCE towards 0 of `achieved` and `launch` at every pose an execution could reach (weights
        `reach_w` [n, W, H, 4, k], `LearnedCritics.reach_maps`) for the (state, skill) pairs whose return
        is 0: had any of those poses achieved the skill or launched it, the execution would have
        succeeded. V is a max over poses, so its own gradient reaches only the largest one; this reaches
        them all (a stray launch probability anywhere gave Drop(key) false values with nothing carried).
        `achieved` counts only for skills without a final action (`has_final` bool[k]: a GoTo succeeds by
        arriving), `launch` only for skills with one: "already achieved" elsewhere than at the start pose
        says nothing about a skill that must act (a Drop that cannot run does not walk to a key it faces).
        `per_skill`: the mean of each skill's own weighted mean (over the skills with a return of 0 in the
        batch), so a skill whose failures are rare (GoTo(door) with only a locked door and no key) weighs
        as much as one that fails often; else one weighted mean over all pairs."""
        w = reach_w * (target == 0)[:, None, None, None, :]
        fin = jnp.asarray(has_final)
        channel = jnp.stack([~fin, fin], axis=-1).astype(jnp.float32)  # [k, 2]: achieved, launch
        bce = (optax.sigmoid_binary_cross_entropy(logit[..., :2], jnp.zeros_like(logit[..., :2])) * channel).sum(-1)
        if not per_skill:
            return (w * bce).sum() / jnp.maximum(w.sum(), 1.0)
        num, den = (w * bce).sum(axis=(0, 1, 2, 3)), w.sum(axis=(0, 1, 2, 3))  # [k]
        seen = den > 0
        return jnp.where(seen, num / jnp.where(seen, den, 1.0), 0.0).sum() / jnp.maximum(seen.sum(), 1)

    def loss(self, params, obs, target, rec, success=None, final=None):
        """MSE of V at the agent's pose against the return, plus `achieved_coef` x `map_loss`."""
        v, logit = jax.vmap(lambda o: self.critics.at_agent(params, o, True, tol=None))(obs)
        x, y, d = jax.vmap(agent_pose)(obs.image)
        err = v - target
        mse = 0.5 * (err ** 2).mean()
        loss = mse
        if self.cfg.achieved_coef:
            loss = loss + self.cfg.achieved_coef * self.map_loss(logit, (x, y, d), target, success, final)
        if self.cfg.negative_coef:
            reach_w = jax.vmap(lambda o: self.critics.reach_maps(params, o))(obs)
            has_final = library_arrays(self.critics.library)["final"] >= 0
            loss = loss + self.cfg.negative_coef * self.negative_loss(logit, reach_w, target, has_final,
                                                                      self.cfg.negative_norm == "per_skill")
        if self.cfg.aux_coef:
            loss = loss + self.cfg.aux_coef * model_loss(logit, rec, library_arrays(self.critics.library)["navigates"])
        return loss, jnp.abs(err).mean(0)

    def update(self, cs: CriticState):
        c = self.cfg
        key, k_s = jax.random.split(cs.key)
        states = shard.constrain(self.sampler.sample(cs.starts, k_s, c.batch)[0], self.mesh)
        out = skill_returns(states, self._policy(cs.policy_params), self.critics.library, self.critics.gamma,
                            trace=self.cfg.aux_coef > 0, poses=self.cfg.aux_coef == 0)
        target, rec = out[0], (out[3] if self.cfg.aux_coef > 0 else None)
        final = out[3] if self.cfg.aux_coef == 0 else None
        (loss, mae), grads = jax.value_and_grad(self.loss, has_aux=True)(cs.params, skill_obs(states), target, rec,
                                                                         out[2], final)
        finite = guard.finite(loss, grads)
        upd, opt = self._tx().update(grads, cs.opt_state, cs.params)
        keep = functools.partial(guard.keep, finite)
        starts = jax.lax.cond(cs.updates % c.refresh_every == c.refresh_every - 1, self.sampler.step,
                              lambda s: s, cs.starts)
        cs = cs.replace(params=keep(optax.apply_updates(cs.params, upd), cs.params),
                        opt_state=keep(opt, cs.opt_state), starts=starts, key=key, updates=cs.updates + 1,
                        nan_step=jnp.where((cs.nan_step < 0) & ~finite, cs.updates, cs.nan_step))
        return cs, {"loss": loss, "mae": mae}

    def chunk(self, cs: CriticState):
        cs, ms = jax.lax.scan(lambda s, _: self.update(s), cs, None, length=self.cfg.updates_per_chunk)
        return cs, {"loss": ms["loss"].mean(), "mae": ms["mae"].mean(0), "nan_step": cs.nan_step,
                    "updates": cs.updates}
