"""Double DQN over a representation of the maze (paper §5.1, App. A.1), as one compiled loop.

`make_train(cfg, env, embed, policy, library)` returns pure functions in PureJaxRL's manner:
`init(key, hp) -> TrainState` and `chunk(state, hp) -> (state, metrics)`, a `lax.scan` of
`cfg.iters_per_chunk` high-level steps, each: read the batch's embedding (kept from the step before),
pick skills epsilon-greedily from Q(Z, .), execute them (`vfs_jax.skills.execute`, up to tau low-level
steps), embed the outcomes once, write the transitions to the replay ring, restart finished episodes
(`AutoReset.restart_indexed`; a restarted env's embedding comes from the pool's, `Trainer._next_x`) and take
`cfg.updates_per_iter` gradient steps. Seeds and hyper-parameter
configs (`HParams`, arrays) are vmapped by the caller; the host side (`vfs_jax.run`) calls `chunk`
between progress updates and checkpoints.

Choices the paper leaves open (documented in docs/ARCHITECTURE.md, measured in results/maze):
- RMSProp as in DQN (Mnih et al. 2015): decay 0.95 ("momentum 0.95" read as the squared-gradient
  decay), centred, eps 0.01 inside the square root (`rms_eps`; smaller values are a variant, README session 41).
- SMDP discounting: `discount="per_step"` bootstraps with gamma ** k for a skill that used k low-level
  steps, `"per_decision"` with gamma per skill.
- Bootstrap through truncation (the episode budget ran out), never through termination.
- Exploration: epsilon-greedy on a linear schedule; with `explore_noop` (on in every `train_maze` preset) an
  env's skill after a one-step no-op is random (`vfs_jax.rl.explore` says why).
- A NaN or inf loss is never applied: the update is skipped and `nan_step` records the first one, so
  the host stops with an error naming it.
"""

import functools
from dataclasses import dataclass, field

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from envs.maze.autoreset import AutoReset, AutoResetState
from vfs_jax import checks, shard
from vfs_jax.rl import explore, guard, noop, replay
from vfs_jax.rl.explore import eps_greedy  # noqa: F401  (re-exported: evaluate and tests import it here)
from vfs_jax.rl.targets import ddqn_targets, n_step_batch  # noqa: F401  (re-exported for the tests)
from vfs_jax.skills.executor import execute_batch
from vfs_jax.vfs import skill_obs

DISCOUNTS = ("per_step", "per_decision")
LOSSES = ("mse", "huber")


@dataclass(frozen=True)
class DDQNConfig:
    """Static DDQN settings (shapes and loop lengths). Sweepable values live in `HParams`."""

    n_envs: int = 64  # parallel envs per seed
    iters_per_chunk: int = 100  # high-level steps per env between host calls
    buffer_size: int = 100_000
    batch_size: int = 256
    learning_starts: int = 2_000  # transitions in replay before the first update
    updates_per_iter: int = 1
    discount: str = "per_decision"
    hidden: tuple[int, ...] = (256, 256, 256)  # + the output layer: four fully connected layers
    q_heads: int = 1  # ablation, > 1: that many Q-networks, each regressed on one target, valued by their min at
    # the argmax of their mean (clipped double Q, Fujimoto et al. 2018: against overestimation); they act by the mean
    x_dropout: float = 0.0  # ablation for VFS + X: each sampled transition's X (the input past the k skill values)
    # is zeroed with this probability, in z and z2 alike, so Q also learns from Z(s) alone (`Trainer.loss`)
    dueling: bool = False  # ablation: Q = V + A - mean(A) over the shared hidden layers (Wang et al. 2016), so a
    # value level shared by every skill is fitted once, not once per skill's output
    layer_norm: bool = False  # ablation: LayerNorm before each hidden ReLU of Q (bounds what Q extrapolates to
    # inputs the replay has not shown; Ball et al. 2023, Gallici et al. 2024); off: the paper's plain MLP
    loss: str = "mse"  # the paper's squared TD error
    rms_decay: float = 0.95
    rms_eps: float = 0.01  # inside the square root (optax's eps_in_sqrt), as DQN's "min squared gradient": updates
    # are lr * g / sqrt(var(g) + rms_eps), so gradients far below sqrt(rms_eps) = 0.1 take SGD steps of lr * 10 (docs)
    max_grad_norm: float = 10.0
    eps_start: float = 1.0
    eps_end: float = 0.05
    explore_noop: bool = False  # an env's skill after a one-step no-op (a skill that did not run) is random, not
    # greedy (`vfs_jax.rl.explore`); off: the paper's epsilon-greedy alone
    action_mask: bool = False  # ablation: act and bootstrap only over skills with V_hat above `Trainer.gate_lo`
    # (0 without it): `Trainer.runnable`
    n_step: int = 1  # 1: the paper's one-step DDQN target; n > 1: n-step returns over decisions (docs)
    critic_gate: bool = False  # a skill whose V_hat <= its threshold `Trainer.gate_lo` is a one-step no-op
    noop_targets: bool = False  # with critic_gate: each sampled state also trains Q(z, o) of every skill o the gate
    # stops there on its exact outcome (z' = z, r = 0, one decision), as if those no-ops were in the batch
    noop_augment: float = 0.0  # with noop_targets: the same exact targets also at a copy of each sampled z whose
    # skill values are each, with this probability, redrawn below their gate (a skill made a no-op there): states
    # the source task seldom shows, such as "no closed door left", which zero-shot MultiRoom does (docs)
    noop_achieved: bool = False  # with noop_targets: skills read as already achieved (V_hat >= `Trainer.gate_hi`)
    # get the same targets: the executor does not start a skill that has succeeded (one step, the state unchanged),
    # exact wherever the critics' three-way reading is (>= 99.76% of held-out states)
    noop_augment_up: float = 0.0  # and each value not redrawn below is, with this probability, redrawn uniformly
    # in [gate, 1]: the copies then cover value patterns away from the replay too (the gated skills stay exact no-ops)
    pool_episode_len: int = 0  # AutoReset episode length in skills (0: max_steps // 8)
    env_shards: int = 1  # env groups, each with its own envs, layout pool and replay, sampled batch_size /
    # env_shards at a time: the unit the env axis is split into over devices (`vfs_jax.shard`)

    def __post_init__(self):
        checks.positive_ints(self, "n_envs", "iters_per_chunk", "buffer_size", "batch_size", "updates_per_iter",
                             "n_step", "env_shards", "q_heads")
        for name in ("n_envs", "batch_size", "buffer_size"):
            if getattr(self, name) % self.env_shards:
                raise ValueError(f"DDQNConfig.{name} must be a multiple of env_shards ({self.env_shards}), "
                                 f"got {getattr(self, name)}")
        if self.n_step > 1 and self.learning_starts < self.n_envs * self.n_step:
            raise ValueError(f"DDQNConfig.learning_starts must be >= n_envs * n_step ({self.n_envs * self.n_step}) "
                             f"when n_step > 1 (a window needs its successors written), got {self.learning_starts}")
        if self.n_step > 1 and self.buffer_size % self.n_envs:
            raise ValueError(f"DDQNConfig.buffer_size must be a multiple of n_envs ({self.n_envs}) when n_step > 1 "
                             f"(each env's transitions sit n_envs slots apart), got {self.buffer_size}")
        if self.learning_starts < 0:
            raise ValueError(f"DDQNConfig.learning_starts must be >= 0, got {self.learning_starts}")
        if self.discount not in DISCOUNTS:
            raise ValueError(f"DDQNConfig.discount must be one of {DISCOUNTS}, got {self.discount!r}")
        if self.loss not in LOSSES:
            raise ValueError(f"DDQNConfig.loss must be one of {LOSSES}, got {self.loss!r}")
        if not (self.hidden and all(isinstance(h, int) and h > 0 for h in self.hidden)):
            raise ValueError(f"DDQNConfig.hidden must be positive ints, got {self.hidden!r}")
        if not 0.0 <= self.x_dropout < 1.0:
            raise ValueError(f"DDQNConfig.x_dropout must be in [0, 1), got {self.x_dropout}")
        if not 0.0 <= self.noop_augment < 1.0:
            raise ValueError(f"DDQNConfig.noop_augment must be in [0, 1), got {self.noop_augment}")
        if not 0.0 <= self.noop_augment_up <= 1.0:
            raise ValueError(f"DDQNConfig.noop_augment_up must be in [0, 1], got {self.noop_augment_up}")
        if self.noop_augment_up and not self.noop_augment:
            raise ValueError("DDQNConfig.noop_augment_up needs noop_augment > 0")
        if self.noop_achieved and not self.noop_targets:
            raise ValueError("DDQNConfig.noop_achieved needs noop_targets (it widens the skills they cover)")
        if self.noop_augment and not self.noop_targets:
            raise ValueError("DDQNConfig.noop_augment needs noop_targets (it adds their exact targets at "
                             "augmented states)")
        if not self.rms_eps > 0:
            raise ValueError(f"DDQNConfig.rms_eps must be > 0, got {self.rms_eps}")
        if not 0.0 <= self.eps_end <= self.eps_start <= 1.0:
            raise ValueError(f"DDQNConfig needs 0 <= eps_end <= eps_start <= 1, got {self.eps_end}, {self.eps_start}")


@struct.dataclass
class HParams:
    """Per-run hyper-parameters as arrays, so a sweep is one vmapped, compiled run."""

    lr: jax.Array
    gamma: jax.Array  # discount per decision, or per low-level step (DDQNConfig.discount)
    eps_decay_iters: jax.Array  # iterations over which epsilon falls from eps_start to eps_end
    target_period: jax.Array  # gradient updates between target-network copies


def hparams(lr=2.5e-4, gamma=0.99, eps_decay_iters=1000, target_period=250) -> HParams:
    if not 0.0 < gamma <= 1.0:
        raise ValueError(f"HParams.gamma must be in (0, 1], got {gamma}")
    return HParams(jnp.float32(lr), jnp.float32(gamma), jnp.int32(eps_decay_iters), jnp.int32(target_period))


class QNetwork(nn.Module):
    """Q(Z, .): fully connected ReLU layers over the embedding, one output per skill (App. A.1)."""

    hidden: tuple[int, ...]
    n_actions: int
    layer_norm: bool = False
    heads: int = 1  # > 1: `heads` such networks with their own params (`DDQNConfig.q_heads`)
    dueling: bool = False  # `DDQNConfig.dueling`

    @nn.compact
    def __call__(self, z, all_heads: bool = False):
        """Q [..., n_actions]; with `heads` > 1 the mean over the heads, or with `all_heads` each [..., heads, n]."""
        if self.heads > 1:
            many = nn.vmap(QNetwork, variable_axes={"params": 0}, split_rngs={"params": True}, in_axes=None,
                           out_axes=-2, axis_size=self.heads)(self.hidden, self.n_actions, self.layer_norm,
                                                              dueling=self.dueling)
            q = many(z)
            return q if all_heads else q.mean(-2)
        x = z
        for h in self.hidden:
            x = nn.Dense(h)(x)
            x = nn.relu(nn.LayerNorm()(x) if self.layer_norm else x)
        q = nn.Dense(self.n_actions)(x)
        if self.dueling:
            q = nn.Dense(1)(x) + q - q.mean(-1, keepdims=True)
        return q[..., None, :] if all_heads else q


@struct.dataclass
class TrainState:
    params: dict
    target: dict
    opt_state: optax.OptState
    buffer: replay.Buffer
    envs: AutoResetState
    x: object  # what the high level reads of the current env states (`Trainer._x`), kept from the last step
    pool_x: object  # the same of every layout in each env group's restart pool [groups, pool, ...]
    key: jax.Array
    iters: jax.Array
    updates: jax.Array
    nan_step: jax.Array  # first gradient update whose loss was not finite (-1: none)
    noop: jax.Array  # bool[n_envs]: the env's last skill did not run (a one-step no-op) and its episode goes on


def epsilon(cfg: DDQNConfig, hp: HParams, it, noop=None):
    """Epsilon at iteration `it`: the schedule's, or with `cfg.explore_noop` one per env, 1 where the env's last
    skill was a no-op (`noop`, bool[n])."""
    eps = explore.schedule(it, hp.eps_decay_iters, cfg.eps_start, cfg.eps_end)
    return explore.after_noop(eps, noop) if cfg.explore_noop and noop is not None else eps


@dataclass(frozen=True)
class Trainer:
    cfg: DDQNConfig
    env: object
    embed: object
    policy: object
    library: tuple
    embed_params: object = ()
    gate_lo: tuple[float, ...] | None = None  # per-skill "not runnable" thresholds of Z (critic_gate, action_mask)
    mesh: object = None  # a `vfs_jax.shard.mesh`: the env groups are split over its "envs" axis
    gate_hi: tuple[float, ...] | None = None  # per-skill "achieved" thresholds of Z (noop_achieved)
    critics: object = None  # the skills' own critics, embed(params, obs) -> Z: what the gate reads where the DDQN's
    # input holds no Z (a baseline encoder, or observations for one trained with the DDQN); None: Z is in the input
    critic_params: object = ()
    qnet: QNetwork = field(init=False)
    autoreset: AutoReset = field(init=False)

    def __post_init__(self):
        if self.online and self.cfg.critic_gate and not self.gate_apart:
            raise ValueError("Trainer: DDQNConfig.critic_gate reads Z(s); an online encoder's replay "
                             f"holds observations ({type(self.embed).__name__}), so pass the skills' critics "
                             "(Trainer.critics)")
        if self.cfg.action_mask and (self.online or self.gate_apart):
            raise ValueError("Trainer: DDQNConfig.action_mask masks Q by the Z(s) in the DDQN's input; this one "
                             f"({type(self.embed).__name__}{', online' if self.online else ''}) holds none")
        if self.gate_apart and not self.cfg.critic_gate:
            raise ValueError("Trainer.critics are read by the critic gate only: set DDQNConfig.critic_gate")
        if self.gate_apart and self.cfg.noop_augment:
            raise ValueError("Trainer: DDQNConfig.noop_augment redraws the Z(s) in the DDQN's input; with the "
                             "critics read apart (Trainer.critics) there is none, so it must be 0")
        if self.cfg.x_dropout and (self.online or self.gate_apart or self.embed.dim <= len(self.library)):
            raise ValueError(f"Trainer: DDQNConfig.x_dropout zeroes the X of a frozen [Z, X] input; this one "
                             f"({type(self.embed).__name__}, width {self.embed.dim}) has none past Z's "
                             f"{len(self.library)} values")
        if self.cfg.noop_targets and not self.cfg.critic_gate:
            raise ValueError("Trainer: DDQNConfig.noop_targets needs critic_gate (the gate is what makes a skill's "
                             "outcome an exact one-step no-op)")
        if self.cfg.noop_achieved and (self.gate_hi is None or len(self.gate_hi) != len(self.library)):
            raise ValueError(f"Trainer: DDQNConfig.noop_achieved needs gate_hi, one threshold per skill "
                             f"({len(self.library)}), got {self.gate_hi!r}")
        if self.cfg.critic_gate and (self.gate_lo is None or len(self.gate_lo) != len(self.library)):
            raise ValueError(f"Trainer: DDQNConfig.critic_gate needs gate_lo, one threshold per skill "
                             f"({len(self.library)}), got {self.gate_lo!r}")
        object.__setattr__(self, "qnet", QNetwork(tuple(self.cfg.hidden), len(self.library), self.cfg.layer_norm,
                                                      self.cfg.q_heads, self.cfg.dueling))
        ep_len = self.cfg.pool_episode_len or max(1, self.env.max_steps // 8)
        # a few layouts regenerated every step (period 1) rather than more every few steps: under the caller's
        # vmap over runs a refresh's `lax.cond` runs either way, and its embedding (`_pool_x`) costs per layout
        object.__setattr__(self, "autoreset", AutoReset.for_batch(self.env, self._per_shard(self.cfg.n_envs),
                                                                  period=1, episode_len=ep_len))

    def _per_shard(self, n: int) -> int:
        return n // self.cfg.env_shards

    def _groups(self, tree):
        """[n, ...] -> [env_shards, n / env_shards, ...], the group axis split over the mesh's env axis."""
        r = self.cfg.env_shards
        return shard.constrain(jax.tree.map(lambda x: x.reshape((r, -1) + x.shape[1:]), tree), self.mesh)

    @staticmethod
    def _flat(tree):
        return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), tree)

    def _shard_keys(self, key):
        """One key per env group; with a single group the key itself (so env_shards=1 is the plain loop)."""
        r = self.cfg.env_shards
        return key[None] if r == 1 else jax.random.split(key, r)

    def _tx(self, lr):
        c = self.cfg
        rms = optax.inject_hyperparams(optax.rmsprop)(learning_rate=lr, decay=c.rms_decay, eps=c.rms_eps,
                                                      centered=True)
        return optax.chain(optax.clip_by_global_norm(c.max_grad_norm), rms)

    @property
    def gate_apart(self) -> bool:
        """The gate reads the skills' critics run apart (`critics`), not the DDQN's input."""
        return self.critics is not None

    def gate_z(self, states, x=None):
        """f32[n, k]: the skill values the critic gate reads at `states`: the critics apart, or `x`'s Z (the
        DDQN's input of those states, `_x`)."""
        if self.gate_apart:
            return self.critics(self.critic_params, skill_obs(states)).astype(jnp.float32)
        return x

    @property
    def online(self) -> bool:
        """The embedding is trained with the Q-network (Raw, VAE, CURL): its params are `params["repr"]`,
        the replay holds observations, and its `aux_loss` joins the TD loss."""
        return bool(getattr(self.embed, "online", False))

    def runnable(self, z, allowed=None):
        """bool[n, k] or None: the skills the policy may pick at Z = `z` [n, k], the action-mask ablation's
        V_hat > `gate_lo` (0 without thresholds) when on, and'ed with `allowed` (bool[k]); None: all."""
        if not self.cfg.action_mask:
            return allowed
        mask = self._above_gate(z)
        return mask if allowed is None else mask & jnp.asarray(allowed, bool)

    def _above_gate(self, z):
        """bool[n, k]: Z above each skill's `gate_lo` (0 without thresholds), the one reading of the critics
        that both the critic gate and the action mask use. `z` may carry more than the k skill values (VFS + X
        reads [Z, X], `encoders.Concat`): only its first k entries are Z."""
        z = z[..., : len(self.library)]
        lo = jnp.zeros(z.shape[-1]) if self.gate_lo is None else jnp.asarray(self.gate_lo, jnp.float32)
        return z > lo

    def _z(self, states):
        return self.embed(self.embed_params, skill_obs(states)).astype(jnp.float32)

    def _x(self, states):
        """What the replay holds of a state: Z(s) for a frozen embedding, the uint8 observation for an online one."""
        return skill_obs(states) if self.online else self._z(states)

    def _grouped_x(self, states):
        """`_x` of grouped states [groups, m, ...], as one batch."""
        return self._groups(self._x(self._flat(states)))

    def _next_x(self, pool_x, envs: AutoResetState, x2, done, idx, slot, refreshed):
        """(x of the restarted batch, pool_x): each step embeds its outcomes once (`x2`, the replay's z2) and
        the pool's regenerated layouts; an env that restarted reads its new layout's x from `pool_x`. So the
        next step's x equals `_x` of its states (tested) without a second embedding of the batch."""
        r = self.autoreset.refresh
        fresh = jax.tree.map(lambda p: jax.vmap(lambda q, c: jax.lax.dynamic_slice_in_dim(q, c, r, 0))(p, slot),
                             envs.pool)
        fx = self._grouped_x(fresh)
        pool_x = jax.tree.map(lambda px, f: jax.vmap(
            lambda q, g, c, now: jnp.where(now, jax.lax.dynamic_update_slice_in_dim(q, g, c, 0), q))(
            px, f, slot, refreshed), pool_x, fx)
        picked = jax.tree.map(lambda px: jax.vmap(lambda q, i: q[i])(px, idx), pool_x)
        d = self._groups(done)
        x = jax.tree.map(lambda p, o: jnp.where(d.reshape(d.shape + (1,) * (o.ndim - 2)), p, o), picked,
                         self._groups(x2))
        return self._flat(x), shard.constrain(pool_x, self.mesh)

    def q_values(self, params, x, all_heads: bool = False):
        """Q(x, .) for replay inputs `x` (`_x`): [n, k], or with `all_heads` each head's [n, heads, k]."""
        if self.online:
            return self.qnet.apply(params["q"], self.embed(params["repr"], x).astype(jnp.float32), all_heads)
        return self.qnet.apply(params, x, all_heads)

    def q_bootstrap(self, target, x):
        """The target net's values to bootstrap from: Q, or with `q_heads` > 1 the min over its heads."""
        return self.q_values(target, x, True).min(-2) if self.cfg.q_heads > 1 else self.q_values(target, x)

    def act(self, params, states):
        """(Q [n, k], Z [n, k] or None): what the high level reads of a batch, and the skill values its gate
        reads (`gate_z`: the input itself for a frozen embedding; None for an online one without critics)."""
        if self.online:
            return self.q_values(params, skill_obs(states)), (self.gate_z(states) if self.gate_apart else None)
        z = self._z(states)
        return self.qnet.apply(params, z), self.gate_z(states, z)

    def execute_batch(self, states, skills, z=None):
        """One skill per env of the batch (`vfs_jax.skills.execute_batch`). With `critic_gate`, a skill
        whose value in `z` (the batch's Z, [n, k]) is at or below its `gate_lo` does not start: the high
        level's own reading of its learned critics, in place of the oracle initiation given skills have."""
        if self.cfg.critic_gate:
            if z is None:
                raise ValueError("Trainer.execute_batch: critic_gate needs the batch's Z")
            allowed = jnp.take_along_axis(self._above_gate(z), skills[:, None], axis=1)[:, 0]
        else:
            allowed = jnp.ones(skills.shape, bool)
        return execute_batch(self.env, states, skills, self.policy, self.library, allowed)

    def init(self, key, hp: HParams) -> TrainState:
        k_net, k_env, key = jax.random.split(key, 3)
        params = self.qnet.init(k_net, jnp.zeros((1, self.embed.dim)))
        x = jnp.zeros(self.embed.dim)
        if self.online:
            params = {"q": params, "repr": self.embed.init(jax.random.fold_in(k_net, 1))}
            x = skill_obs(self.env.reset(k_env))  # an example of the observation the replay holds
        example = {"z": x, "a": jnp.int32(0), "r": jnp.float32(0), "z2": x, "term": jnp.bool_(False),
                   "trunc": jnp.bool_(False), "k": jnp.int32(0)}
        if self._keeps_mask:
            example["g"] = jnp.zeros(len(self.library), bool)
        n_env, n_buf = self._per_shard(self.cfg.n_envs), self._per_shard(self.cfg.buffer_size)
        keys = self._shard_keys(k_env)
        envs = shard.constrain(jax.vmap(lambda k: self.autoreset.reset(k, n_env))(keys), self.mesh)
        buffer = shard.constrain(jax.vmap(lambda _: replay.init(n_buf, example))(keys), self.mesh)
        x = self._x(shard.constrain(self._flat(envs.env_state), self.mesh))
        pool_x = shard.constrain(self._grouped_x(envs.pool), self.mesh)
        return TrainState(params=params, target=params, opt_state=self._tx(hp.lr).init(params), buffer=buffer,
                          envs=envs, x=x, pool_x=pool_x, key=key, iters=jnp.int32(0), updates=jnp.int32(0),
                          nan_step=jnp.int32(-1), noop=jnp.zeros(self.cfg.n_envs, bool))

    @property
    def _keeps_mask(self) -> bool:
        """The replay keeps each state's no-op mask ("g"): the no-op targets' skills, read apart from x."""
        return self.gate_apart and self.cfg.noop_targets

    def _discount(self, k, gamma):
        return gamma ** k.astype(jnp.float32) if self.cfg.discount == "per_step" else jnp.full(k.shape, gamma)

    def loss(self, params, target, batch, gamma, key=None):
        """Squared (or Huber) TD error of Q(z, a) against the Double-DQN target, plus an online embedding's
        weighted `aux_loss`. `batch` holds one-step transitions, or with `n_step` > 1 windows [B, n] of one
        env's consecutive transitions (`n_step_batch`)."""
        c = self.cfg
        if c.n_step > 1:
            batch = n_step_batch(batch, self._discount(batch["k"], gamma))
            disc = batch["disc"]
        else:
            disc = self._discount(batch["k"], gamma)
        if c.x_dropout:
            if key is None:
                raise ValueError("Trainer.loss: DDQNConfig.x_dropout draws its masks from `key`, got None")
            batch = self._drop_x(batch, jax.random.fold_in(key, 2))
        q = self.q_values(params, batch["z"], True)  # each head's [B, heads, k] (a plain Q-network: one head)
        q_sa = jnp.take_along_axis(q, batch["a"][:, None, None], axis=-1)[..., 0]
        mask = self.runnable(batch["z2"])
        y = ddqn_targets(self.q_values(params, batch["z2"]), self.q_bootstrap(target, batch["z2"]), batch["r"],
                         disc, batch["term"], mask)
        loss = self._per_error(q_sa - jax.lax.stop_gradient(y)[:, None]).mean()
        q_sa = q_sa.mean(-1)
        if c.noop_targets:
            loss = loss + noop.loss(self, target, batch["z"], q, gamma, batch.get("g"))
            if c.noop_augment:
                if key is None:
                    raise ValueError("Trainer.loss: DDQNConfig.noop_augment draws its states from `key`, got None")
                z_aug = noop.gated_copy(self, batch["z"], jax.random.fold_in(key, 1))
                loss = loss + noop.loss(self, target, z_aug, self.q_values(params, z_aug, True), gamma)
        if self.online:
            loss = loss + self.embed.aux_weight * self.embed.aux_loss(params["repr"], batch["z"], key)
        return loss, q_sa.mean()

    def _drop_x(self, batch, key):
        """`x_dropout`: the batch with the X part (past the k skill values) of z and z2 zeroed for a random subset
        of its transitions (one draw per transition, so the target is Q's over Z(s') alone too)."""
        k = len(self.library)
        drop = jax.random.bernoulli(key, self.cfg.x_dropout, batch["z"].shape[:1])[:, None]
        zero = lambda z: z.at[:, k:].set(jnp.where(drop, 0.0, z[:, k:]))
        return {**batch, "z": zero(batch["z"]), "z2": zero(batch["z2"])}

    def _per_error(self, err):
        """The loss of each TD error: squared (the paper's) or Huber (`DDQNConfig.loss`)."""
        return 0.5 * err ** 2 if self.cfg.loss == "mse" else optax.huber_loss(err)

    def _update(self, ts: TrainState, hp: HParams, key):
        c = self.cfg
        n, stride = self._per_shard(c.batch_size), self._per_shard(c.n_envs)
        draw = ((lambda b, k: replay.sample_windows(b, k, n, c.n_step, stride)) if c.n_step > 1
                else (lambda b, k: replay.sample(b, k, n)))
        k_draw, k_aux = jax.random.split(key)
        batch = self._flat(shard.constrain(jax.vmap(draw)(ts.buffer, self._shard_keys(k_draw)), self.mesh))
        (loss, q), grads = jax.value_and_grad(self.loss, has_aux=True)(ts.params, ts.target, batch, hp.gamma, k_aux)
        finite = guard.finite(loss, grads)
        upd, opt_state = self._tx(hp.lr).update(grads, ts.opt_state, ts.params)
        params = optax.apply_updates(ts.params, upd)
        keep = functools.partial(guard.keep, finite)
        updates = ts.updates + finite.astype(jnp.int32)
        params = keep(params, ts.params)
        target = jax.tree.map(lambda t, p: jnp.where(finite & (updates % hp.target_period == 0), p, t),
                              ts.target, params)
        nan_step = jnp.where((ts.nan_step < 0) & ~finite, ts.updates, ts.nan_step)
        ts = ts.replace(params=params, target=target, opt_state=keep(opt_state, ts.opt_state), updates=updates,
                        nan_step=nan_step)
        return ts, jnp.where(finite, loss, 0.0), jnp.where(finite, q, 0.0)

    def iteration(self, ts: TrainState, hp: HParams):
        c = self.cfg
        key, k_eps, k_rand, k_upd = jax.random.split(ts.key, 4)
        states = shard.constrain(self._flat(ts.envs.env_state), self.mesh)
        x = ts.x  # `_x(states)`, embedded at the end of the previous step
        q = self.q_values(ts.params, x)
        z = None if self.online else x
        zg = self.gate_z(states, z) if c.critic_gate else None
        a = eps_greedy(k_eps, k_rand, q, epsilon(c, hp, ts.iters, ts.noop), self.runnable(z))
        res = self.execute_batch(states, a, zg)
        x2 = self._x(res.state)
        row = {"z": x, "a": a, "r": res.reward, "z2": x2, "term": res.terminated, "trunc": res.truncated,
               "k": res.steps}
        if self._keeps_mask:
            row["g"] = noop.mask(self, zg)
        new = self._groups(row)
        buf = shard.constrain(jax.vmap(replay.add)(ts.buffer, new), self.mesh)
        envs, idx, slot, refreshed = jax.vmap(self.autoreset.restart_indexed)(ts.envs, self._groups(res.state),
                                                                              self._groups(res.done))
        envs = shard.constrain(envs, self.mesh)
        x_next, pool_x = self._next_x(ts.pool_x, envs, x2, res.done, idx, slot, refreshed)
        ts = ts.replace(buffer=buf, envs=envs, x=x_next, pool_x=pool_x, key=key, iters=ts.iters + 1,
                        noop=~res.ran & ~res.done)
        ready = buf.size.sum() >= c.learning_starts

        def learn(ts):
            def one(carry, k):
                ts, lsum, qsum = carry
                ts, loss, qm = self._update(ts, hp, k)
                return (ts, lsum + loss, qsum + qm), None

            (ts, lsum, qsum), _ = jax.lax.scan(one, (ts, 0.0, 0.0), jax.random.split(k_upd, c.updates_per_iter))
            return ts, lsum / c.updates_per_iter, qsum / c.updates_per_iter

        ts, loss, qm = jax.lax.cond(ready, learn, lambda ts: (ts, jnp.float32(0), jnp.float32(0)), ts)
        success = res.terminated & (res.reward > 0)
        m = {"loss": loss, "q": qm, "learned": ready.astype(jnp.float32), "episodes": res.done.sum(),
             "successes": success.sum(), "low_steps": res.steps.sum()}
        return ts, m

    def chunk(self, ts: TrainState, hp: HParams):
        """`iters_per_chunk` high-level steps. Metrics: sums over the chunk (episodes, successes, low-level
        steps) and the mean loss / Q over the steps that learned."""
        ts, ms = jax.lax.scan(lambda t, _: self.iteration(t, hp), ts, None, length=self.cfg.iters_per_chunk)
        n_learn = jnp.maximum(ms["learned"].sum(), 1.0)
        mean = lambda x: (x * ms["learned"]).sum() / n_learn
        return ts, {"loss": mean(ms["loss"]), "q": mean(ms["q"]),
                    "episodes": ms["episodes"].sum(), "successes": ms["successes"].sum(),
                    "low_steps": ms["low_steps"].sum(), "nan_step": ts.nan_step, "updates": ts.updates}
