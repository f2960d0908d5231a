"""A2C for the GoTo skills from a sparse outcome reward (paper §5: +1 when the skill succeeds within
tau, 0 otherwise; no shaping, no relabelling), in PureJaxRL's manner.

Each env is one skill episode: a start state drawn from the `StartSampler` pool (any task, any
mid-task state) and a GoTo skill whose object is present and not yet reached. It ends on success,
after tau steps, or when the maze episode terminates (stepping onto the goal). `make_train` gives
`init(key) -> A2CState` and `chunk(state) -> (state, metrics)`: `updates_per_chunk` updates, each a
`lax.scan` rollout of `n_steps` x `n_envs` then one gradient step on the GAE(lambda) advantages.
Defaults are those of `lcswillems/rl-starter-files` (the paper's A2C): lr 1e-3, gamma 0.99,
lambda 0.95, entropy 0.01, value 0.5, grad-norm 0.5, RMSProp alpha 0.99 / eps 1e-8, 16 envs x 8 steps.
"""

import functools
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import optax
from flax import struct

from envs.maze import core
from vfs_jax import checks, shard
from vfs_jax.nets import NAV_ACTIONS
from vfs_jax.rl import guard
from vfs_jax.skills import oracle
from vfs_jax.skills.executor import present
from vfs_jax.skills.learned import SkillNet
from vfs_jax.skills.starts import Starts, StartSampler
from vfs_jax.vfs import skill_obs

_NAV = jnp.asarray(NAV_ACTIONS, jnp.int32)


@dataclass(frozen=True)
class A2CConfig:
    n_envs: int = 16  # skill executions per update (each a whole rollout of <= tau steps)
    updates_per_chunk: int = 100
    lr: float = 1e-3
    gamma: float = 0.99
    gae_lambda: float = 0.95
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    rms_alpha: float = 0.99
    rms_eps: float = 1e-8
    feasible_frac: float = 0.8  # share of episodes whose goal the oracle can reach within tau (a curriculum
    # over start states only: the reward stays the sparse success)
    aux_coef: float = 1.0  # auxiliary reward and move prediction (0: plain A2C)
    refresh_every: int = 8  # updates between walker steps of the start-state pool

    def __post_init__(self):
        checks.positive_ints(self, "n_envs", "updates_per_chunk", "refresh_every")
        for name in ("gamma", "gae_lambda"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise ValueError(f"A2CConfig.{name} must be in (0, 1], got {getattr(self, name)}")
        if self.lr <= 0:
            raise ValueError(f"A2CConfig.lr must be > 0, got {self.lr}")


def gae(rewards, values, dones, last_value, gamma, lam):
    """(advantages, returns), each [T, ...]: generalised advantage estimation over a rollout, where
    `dones[t]` ends the episode after step t (no bootstrap across it)."""
    def back(carry, x):
        adv_next, v_next = carry
        r, v, d = x
        nd = 1.0 - d.astype(jnp.float32)
        delta = r + gamma * v_next * nd - v
        adv = delta + gamma * lam * nd * adv_next
        return (adv, v), adv

    _, adv = jax.lax.scan(back, (jnp.zeros_like(last_value), last_value), (rewards, values, dones), reverse=True)
    return adv, adv + values


@struct.dataclass
class A2CState:
    params: dict
    opt_state: optax.OptState
    starts: Starts
    key: jax.Array
    updates: jax.Array
    nan_step: jax.Array


@dataclass(frozen=True)
class A2C:
    cfg: A2CConfig
    net: SkillNet
    sampler: StartSampler
    mesh: object = None  # a `vfs_jax.shard.mesh`: each update's skill episodes are split over its "envs" axis

    def _tx(self):
        c = self.cfg
        return optax.chain(optax.clip_by_global_norm(c.max_grad_norm),
                           optax.rmsprop(c.lr, decay=c.rms_alpha, eps=c.rms_eps))

    def _kind_obj(self, slot):
        p = oracle.library_arrays(self.sampler.library)
        ids = jnp.asarray(self.net.skills)[slot]
        return oracle.param(p, "kind", ids), oracle.param(p, "obj", ids)

    def new_episodes(self, starts: Starts, key, n: int):
        """(states, slots): n pool states, each with a uniformly drawn learned skill: with probability
        `feasible_frac` one the oracle can run from there (when there is one), else one whose object is
        present and not already reached (any learned skill when none is)."""
        k_s, k_o = jax.random.split(key)
        states, _ = self.sampler.sample(starts, k_s, n)
        states = states.replace(step_count=jnp.zeros_like(states.step_count))
        kinds, objs = (jnp.asarray(oracle.library_arrays(self.sampler.library)[f])[jnp.asarray(self.net.skills)]
                       for f in ("kind", "obj"))

        def ok(s):
            return jax.vmap(lambda k, o: present(s, o) & ~oracle.success(s, k, o))(kinds, objs)

        valid = jax.vmap(ok)(states)
        runnable = jax.vmap(lambda s: oracle.analyse(s, self.sampler.library)[1][jnp.asarray(self.net.skills)])(states)
        k_o, k_f = jax.random.split(k_o)
        feasible = (jax.random.uniform(k_f, (n,)) < self.cfg.feasible_frac)[:, None] & runnable.any(-1, keepdims=True)
        valid = jnp.where(feasible, runnable, valid)
        logits = jnp.where(valid.any(-1, keepdims=True), jnp.where(valid, 0.0, -jnp.inf), 0.0)
        return states, jax.random.categorical(k_o, logits).astype(jnp.int32)

    def _maps(self, params, states, slot):
        obs = skill_obs(states)
        return jax.vmap(lambda o, s: self.net.maps(params, o.image, o.carrying, s))(obs, slot)

    def init(self, key, starts: Starts) -> A2CState:
        k_net, key = jax.random.split(key)
        params = self.net.init(k_net)
        return A2CState(params, self._tx().init(params), starts, key, jnp.int32(0), jnp.int32(-1))

    def rollout(self, params, states, slot, key, greedy: bool = False):
        """Run one skill execution per env (up to tau steps) from the map of its start state, as the
        executor does. Returns per-step [tau, n] records (pose, action, reward, alive, value)."""
        m = self._maps(params, states, slot)
        kind, obj = jax.vmap(self._kind_obj)(slot)
        n = slot.shape[0]
        rows = jnp.arange(n)

        def one(carry, k):
            s, alive = carry
            x, y, d = s.agent_pos[:, 0], s.agent_pos[:, 1], s.agent_dir
            logits = m["logits"][rows, x, y, d]
            value = m["value"][rows, x, y, d]
            action = (jnp.argmax(logits, -1) if greedy else jax.random.categorical(k, logits)).astype(jnp.int32)
            ts = jax.vmap(core.step)(s, _NAV[action])
            succ = jax.vmap(oracle.success)(ts.state, kind, obj)
            done = succ | ts.terminated
            s2 = jax.tree.map(lambda a, b: jnp.where(alive.reshape((n,) + (1,) * (a.ndim - 1)), a, b), ts.state, s)
            nx, ny, nd = ts.state.agent_pos[:, 0], ts.state.agent_pos[:, 1], ts.state.agent_dir
            moved = (nx != x) | (ny != y)
            rec = {"x": x, "y": y, "d": d, "action": action, "reward": (succ & alive).astype(jnp.float32),
                   "alive": alive, "done": done | ~alive, "value": value, "x2": nx, "y2": ny, "d2": nd,
                   "moved": moved}
            return (s2, alive & ~done), rec

        (final, _), recs = jax.lax.scan(one, (states, jnp.ones(n, bool)), jax.random.split(key, self.net.tau))
        recs["done"] = recs["done"].at[-1].set(True)  # tau ends the execution: a failure, not a time limit
        return final, recs

    def loss(self, params, states, slot, recs, adv, ret):
        c = self.cfg
        m = self._maps(params, states, slot)
        rows = jnp.arange(slot.shape[0])[None, :]
        at = lambda k, x, y, d: m[k][rows, recs[x], recs[y], recs[d]]
        logits = at("logits", "x", "y", "d")  # [tau, n, 3]
        value = at("value", "x", "y", "d")
        w = recs["alive"].astype(jnp.float32)
        total = jnp.maximum(w.sum(), 1.0)
        logp = jax.nn.log_softmax(logits)
        a_logp = jnp.take_along_axis(logp, recs["action"][..., None], axis=-1)[..., 0]
        pg = -(w * a_logp * jax.lax.stop_gradient(adv)).sum() / total
        vf = 0.5 * (w * (value - jax.lax.stop_gradient(ret)) ** 2).sum() / total
        ent = -(w * (jnp.exp(logp) * logp).sum(-1)).sum() / total
        # auxiliary model losses on the same transitions: did the step reach the skill's goal (the
        # sparse reward itself, at the pose it led to), and did a forward move move the agent
        bce = lambda logit, y: optax.sigmoid_binary_cross_entropy(logit, y.astype(jnp.float32))
        # class-balanced: a success is one pose among hundreds visited
        pos = w * recs["reward"]
        e = bce(at("achieved", "x2", "y2", "d2"), recs["reward"] > 0)
        reward_loss = ((pos * e).sum() / jnp.maximum(pos.sum(), 1.0)
                       + ((w - pos) * e).sum() / jnp.maximum((w - pos).sum(), 1.0))
        fwd = w * (recs["action"] == 2)
        move_loss = (fwd * bce(at("passable", "x", "y", "d"), recs["moved"])).sum() / jnp.maximum(fwd.sum(), 1.0)
        aux = reward_loss + move_loss
        total_loss = pg + c.vf_coef * vf - c.ent_coef * ent + c.aux_coef * aux
        return total_loss, {"pg": pg, "vf": vf, "entropy": ent, "aux": aux}

    def update(self, ts: A2CState) -> tuple[A2CState, dict]:
        c = self.cfg
        key, k_new, k_roll = jax.random.split(ts.key, 3)
        states, slot = shard.constrain(self.new_episodes(ts.starts, k_new, c.n_envs), self.mesh)
        _, recs = self.rollout(ts.params, states, slot, k_roll)
        adv, ret = gae(recs["reward"], recs["value"], recs["done"], jnp.zeros(c.n_envs), c.gamma, c.gae_lambda)
        (loss, aux), grads = jax.value_and_grad(self.loss, has_aux=True)(ts.params, states, slot, recs, adv, ret)
        finite = guard.finite(loss, grads)
        upd, opt = self._tx().update(grads, ts.opt_state, ts.params)
        keep = functools.partial(guard.keep, finite)
        params = keep(optax.apply_updates(ts.params, upd), ts.params)
        starts = jax.lax.cond(ts.updates % c.refresh_every == c.refresh_every - 1, self.sampler.step,
                              lambda s: s, ts.starts)
        nan_step = jnp.where((ts.nan_step < 0) & ~finite, ts.updates, ts.nan_step)
        ts = ts.replace(params=params, opt_state=keep(opt, ts.opt_state), starts=starts, key=key,
                        updates=ts.updates + 1, nan_step=nan_step)
        m = {"loss": loss, **aux, "episodes": jnp.float32(c.n_envs), "successes": recs["reward"].sum(),
             "steps": recs["alive"].sum().astype(jnp.float32)}
        return ts, m

    def chunk(self, ts: A2CState):
        ts, ms = jax.lax.scan(lambda t, _: self.update(t), ts, None, length=self.cfg.updates_per_chunk)
        out = {k: ms[k].mean() for k in ("loss", "pg", "vf", "entropy", "aux")}
        out.update({k: ms[k].sum() for k in ("episodes", "successes", "steps")})
        return ts, {**out, "nan_step": ts.nan_step, "updates": ts.updates}
