"""Learned GoTo skills: a value-iteration policy network (`vfs_jax.nets`) and the executor's `Policy`.

`SkillNet` maps an observation (any grid size) and a learned-skill slot to logits over the three
navigation moves (left, right, forward) at every pose, plus a value for the actor-critic's baseline.
A GoTo skill only walks (it never toggles or picks up), so the grid is static while it runs and
`LearnedPolicy.begin` computes the whole map once per execution; `act` reads the agent's pose.
`shared=True` is one network conditioned on the skill (a skill embedding); `shared=False` stacks one
independent parameter set per skill. The given skills (Pickup, Drop, Open, Unlock) stay the oracle's.
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from envs.maze import constants as C
from vfs_jax.chunks import chunked, compacted, resolve
from vfs_jax.nets import NAV_ACTIONS, PoseMaps, agent_pose, blank_agent, pose_hidden, pose_out, value_iteration
from vfs_jax.skills import oracle
from vfs_jax.skills.library import Skill
from vfs_jax.vfs import SkillObs, skill_obs

_NAV = jnp.asarray(NAV_ACTIONS, jnp.int32)
COMPACT = 8  # `LearnedPolicy.compact` on the CPU (docs/BENCHMARKS.md, session 31)


def goto_ids(library: tuple[Skill, ...]) -> tuple[int, ...]:
    return tuple(i for i, s in enumerate(library) if s.kind == "goto")


@dataclass(frozen=True)
class SkillNet:
    """Navigation policies for `len(skills)` learned skills (`skills`: their library ids)."""

    skills: tuple[int, ...]
    tau: int = 50
    gamma: float = 0.99  # the value map's discount (the actor-critic's gamma: the map is also its baseline)
    beta: float = 100.0  # initial inverse temperature of the logits beta * log Q
    shared: bool = True
    features: int = 16
    hidden: int = 32

    def __post_init__(self):
        if not self.skills:
            raise ValueError("SkillNet.skills must list at least one learned skill id")
        if self.tau < 1:
            raise ValueError(f"SkillNet.tau must be >= 1, got {self.tau}")

    @property
    def n(self) -> int:
        return len(self.skills)

    @property
    def module(self) -> PoseMaps:
        return PoseMaps(n_heads=1, n_cond=self.n if self.shared else 0, features=self.features, hidden=self.hidden)

    def init(self, key):
        img = jnp.zeros((7, 7, 3), jnp.uint8).at[..., 0].set(C.EMPTY)
        car = jnp.zeros(2, jnp.uint8)

        def one(k):
            k1, _ = jax.random.split(k)
            body = self.module.init(k1, img, car, jnp.int32(0))
            return {"body": body, "log_beta": jnp.float32(np.log(self.beta)), "v_scale": jnp.float32(1.0),
                    "v_bias": jnp.float32(0.0)}

        heads = ("log_beta", "v_scale", "v_bias")
        if self.shared:
            p = one(key)
            return {**p, **{k: jnp.full(self.n, p[k]) for k in heads}}
        return jax.vmap(one)(jax.random.split(key, self.n))

    def _for_slot(self, params, slot):
        if self.shared:
            return {**params, **{k: params[k][slot] for k in ("log_beta", "v_scale", "v_bias")}}
        return jax.tree.map(lambda x: x[slot], params)

    def maps(self, params, image, carrying, slot, fast: bool = False):
        """For one observation and skill slot, a dict of maps over poses [W, H, 4]: `logits` [..., 3] =
        beta * log Q of the three moves; `value` the actor-critic's baseline, an affine function of the
        value map (gradient stopped, so the baseline never bends the model); `achieved` and `passable`,
        the logits the auxiliary model losses train. `fast` (inference: the executor's `begin`) reads the
        body through `nets.pose_hidden` and computes only the two output columns the map uses."""
        slot = jnp.asarray(slot, jnp.int32)
        p = self._for_slot(params, slot)
        if fast:  # the (achieved, passable) columns only: the launch column is never read
            ach, pas = jnp.moveaxis(pose_out(p["body"], pose_hidden(self.module, p["body"], blank_agent(image),
                                                                    carrying, slot), (0, 2)), -1, 0)
        else:
            logit = self.module.apply(p["body"], blank_agent(image), carrying, slot)[..., 0, :]
            ach, pas = logit[..., 0], logit[..., 2]
        a, q = jax.nn.sigmoid(ach), jax.nn.sigmoid(pas)
        v, qnav = value_iteration(a, jnp.zeros_like(a), q, self.gamma, self.tau)
        logits = jnp.exp(p["log_beta"]) * jnp.log(self.gamma * qnav + 1e-6)
        return {"logits": logits, "value": p["v_scale"] * jax.lax.stop_gradient(v) + p["v_bias"],
                "achieved": ach, "passable": pas}

    def act_value(self, params, obs: SkillObs, slot):
        """(logits[3], value) at the agent's pose (one observation)."""
        m = self.maps(params, obs.image, obs.carrying, slot)
        x, y, d = agent_pose(obs.image)
        return m["logits"][x, y, d], m["value"][x, y, d]


@dataclass(frozen=True)
class LearnedPolicy:
    """The executor's `Policy`: learned, greedy navigation for `net.skills`, the oracle for the rest.
    Learned skills are not gated (paper §3: a learned skill has no initiation set)."""

    library: tuple[Skill, ...]
    net: SkillNet
    params: object = None  # the SkillNet params (a pytree; pass as a jit argument through `with_params`)
    # `begin`'s map under vmap, this many states at a time (`vfs_jax.chunks`; None: the backend's default)
    chunk: int | None = None
    # `begin_batch`: the GoTo maps of only the executions that run a learned skill, this many at a time
    # (`vfs_jax.chunks.compacted`); 0: every state's map in one vmap; None: COMPACT on the CPU, 0 elsewhere
    compact: int | None = None

    def _key(self):
        return (self.library, self.net, self.chunk, self.compact)

    def __hash__(self):
        return hash(self._key())

    def __eq__(self, other):
        return isinstance(other, LearnedPolicy) and self._key() == other._key()

    def with_params(self, params) -> "LearnedPolicy":
        return LearnedPolicy(self.library, self.net, params, self.chunk, self.compact)

    @property
    def gated(self) -> tuple[bool, ...]:
        return tuple(i not in self.net.skills for i in range(len(self.library)))

    def groups(self):
        """For `policy_eval.skill_groups`: each learned skill alone (measured: five GoTo skills in one
        vmapped program ran 1.6x slower at batch 32, for 2 s less compile), the given ones in one program
        (the same run time, 7 s less compile)."""
        given = tuple(i for i in range(len(self.library)) if i not in self.net.skills)
        return [((i,), self) for i in self.net.skills] + [(given, oracle.OraclePolicy(self.library))]

    def _slot(self, skill):
        table = np.full(len(self.library), -1, np.int32)
        table[list(self.net.skills)] = np.arange(self.net.n)
        return jnp.asarray(table)[skill]

    def _static_slot(self, skill):
        """The slot of a concrete skill id (only that branch is then traced), else None."""
        if isinstance(skill, (int, np.integer)):
            return self.net.skills.index(int(skill)) if int(skill) in self.net.skills else -1
        return None

    def begin(self, state, skill):
        static = self._static_slot(skill)
        ctx = {}
        if static is None or static < 0:
            ctx["layers"] = oracle.OraclePolicy(self.library).begin(state, skill)
        if static is None or static >= 0:
            obs = skill_obs(state)
            slot = jnp.maximum(self._slot(skill), 0) if static is None else static
            logits = lambda p, o, i: self.net.maps(p, o.image, o.carrying, i, fast=True)["logits"]
            ctx["logits"] = chunked(logits, self.chunk)(self.params, obs, slot)
        return ctx

    def begin_batch(self, states, skills, runs):
        """`begin` for a batch (`executor.execute_batch`): skill ids int[n] (in range), `runs` bool[n] (the
        execution starts). With `compact` > 0 the GoTo map, most of a learned execution's cost, is computed
        only where a learned skill runs (elsewhere `act` never reads it); the oracle's layers for every state."""
        size = resolve(self.compact) if self.compact is not None else (COMPACT if jax.default_backend() == "cpu"
                                                                        else 0)
        if size == 0:
            return jax.vmap(self.begin)(states, skills)
        ctx = {"layers": jax.vmap(oracle.OraclePolicy(self.library).begin)(states, skills)}
        slot = self._slot(skills)
        logits = lambda o, i: self.net.maps(self.params, o.image, o.carrying, i, fast=True)["logits"]
        ctx["logits"] = compacted(logits, runs & (slot >= 0), skill_obs(states), jnp.maximum(slot, 0), size=size)
        return ctx

    def act(self, ctx, state, skill):
        if "logits" in ctx:
            learned = _NAV[jnp.argmax(ctx["logits"][state.agent_pos[0], state.agent_pos[1], state.agent_dir])]
        if "layers" in ctx:
            given = oracle.OraclePolicy(self.library).act(ctx["layers"], state, skill)
        if "logits" not in ctx:
            return given
        if "layers" not in ctx:
            return learned
        return jnp.where(self._slot(skill) >= 0, learned, given)
