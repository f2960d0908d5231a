"""Probe why the DDQN over VFS + X does not learn (issue 17, session 39): the cpu preset's learner on one task
for a few chunks, reading [Z(s), X(s)] for several X, and printing each chunk's training success and mean Q.

    python -m experiments.probe_concat [--task MultiRoom-N4-S5] [--variants vfs,zero,same,layout,cpc]
        [--chunks 6] [--cpc-dir runs/repr/cpc/cpu] [--scale 1.0] [--gamma G] [--target-period T] [--n-step N]
        [--no-noop-targets] [--fixed-layouts] [--layer-norm] [--q-heads H] [--x-dropout P] [--dueling]
        [--rms-eps E] [--json PATH]

X: `zero` (13 zeros: the Concat path with no information), `same` (Z(s) again), `layout` (a fixed random
projection of the wall map: names the layout, says nothing of the state), `cpc` (the offline CPC encoder of
`--cpc-dir`; it and `layout` times `--scale`), `vfs` (Z(s) alone). The skills are the learned ones of `--skills`
with their critic gate and the preset's no-op targets, as in `make train-maze`. `--fixed-layouts` keeps the env
pool's layouts for the whole run (never refreshed), to tell generalisation over layouts from learning at all.
`--layer-norm`, `--q-heads`, `--x-dropout`, `--dueling` and `--rms-eps` set the DDQN ablations of `DDQNConfig`.
REDUCED: one seed, a few chunks; training success is over the episodes each chunk ends (epsilon-greedy).
"""

import argparse
import dataclasses
import json
import pathlib
import sys
import time

import jax
import jax.numpy as jnp

from envs.maze import autoreset as AR
from envs.maze import constants as C
from experiments import maze_reprs as R
from experiments import runinfo
from experiments import train_maze as T
from vfs_jax.repr.base import zero_loss
from vfs_jax.repr.encoders import SIZE, Concat, padded

VARIANTS = ("vfs", "zero", "same", "layout", "cpc")


class _FrozenX:
    """What the DDQN asks of an X beside its call: a width (that of `inner`) and no auxiliary loss."""

    aux_loss = staticmethod(zero_loss)

    @property
    def dim(self) -> int:
        return self.inner.dim


@dataclasses.dataclass(frozen=True)
class Derived(_FrozenX):
    """X(s) with no params of its own, from Z(s) (`zero`, `same`; `inner` is Z's embedding, `z_params` its
    params) or the observation's walls (`layout`)."""

    inner: object
    z_params: object
    kind: str

    def init(self, key):
        return ()

    def __call__(self, params, obs):
        if self.kind == "layout":
            walls = (padded(obs, SIZE).image[..., 0] == C.WALL).astype(jnp.float32)
            proj = jax.random.normal(jax.random.PRNGKey(7), (SIZE * SIZE, self.dim)) / 5.0
            return walls.reshape(walls.shape[:-2] + (SIZE * SIZE,)) @ proj
        z = self.inner(self.z_params, obs).astype(jnp.float32)
        return jnp.zeros_like(z) if self.kind == "zero" else z


@dataclasses.dataclass(frozen=True)
class Scaled(_FrozenX):
    """A frozen encoder's codes (`inner`) times `s`."""

    inner: object
    s: float

    def init(self, key):
        return self.inner.init(key)

    def __call__(self, params, obs):
        return self.inner(params, obs) * self.s


@dataclasses.dataclass(frozen=True)
class Probe:
    """What `train_maze._compiled` asks of a representation: `build` and `input_has_z`."""

    kind: str
    cpc_dir: str = ""
    scale: float = 1.0
    input_has_z = True

    def build(self, z, z_params, repr_dir=""):
        if self.kind == "vfs":
            return z, z_params
        if self.kind == "cpc":
            _, x, x_params = R.load_encoder(self.cpc_dir)
            return Concat(z, Scaled(x, self.scale) if self.scale != 1.0 else x), (z_params, x_params)
        x = Derived(z, z_params, self.kind)
        return Concat(z, Scaled(x, self.scale) if self.scale != 1.0 and self.kind == "layout" else x), (z_params, ())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--task", default="MultiRoom-N4-S5", choices=T.TABLE1)
    ap.add_argument("--variants", default="vfs,zero,same,layout,cpc")
    ap.add_argument("--chunks", type=int, default=6)
    ap.add_argument("--skills", default="runs/skills/cpu")
    ap.add_argument("--cpc-dir", default="runs/repr/cpc/cpu")
    ap.add_argument("--scale", type=float, default=1.0)
    ap.add_argument("--gamma", type=float, default=None)
    ap.add_argument("--target-period", type=int, default=None, help="updates between target copies (preset's: 500)")
    ap.add_argument("--n-step", type=int, default=1)
    ap.add_argument("--no-noop-targets", action="store_true")
    ap.add_argument("--fixed-layouts", action="store_true")
    ap.add_argument("--layer-norm", action="store_true", help="LayerNorm in Q's hidden layers (DDQNConfig.layer_norm)")
    ap.add_argument("--q-heads", type=int, default=1, help="clipped double Q over this many heads (DDQNConfig.q_heads)")
    ap.add_argument("--dueling", action="store_true", help="a dueling Q-network (DDQNConfig.dueling)")
    ap.add_argument("--x-dropout", type=float, default=0.0, help="zero X in this share of the sampled transitions "
                    "(DDQNConfig.x_dropout)")
    ap.add_argument("--rms-eps", type=float, default=None,
                    help="RMSProp's epsilon, inside the square root as DQN's (DDQNConfig.rms_eps; preset's: 0.01)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    variants = a.variants.split(",")
    if bad := [v for v in variants if v not in VARIANTS]:
        raise SystemExit(f"--variants: {bad} not among {', '.join(VARIANTS)}")
    if a.chunks < 1:
        raise SystemExit(f"--chunks must be >= 1, got {a.chunks}")
    if a.fixed_layouts:  # the pool is filled once and never refreshed
        plain = AR.AutoReset.for_batch.__func__
        AR.AutoReset.for_batch = classmethod(lambda cls, *x, **k: dataclasses.replace(plain(cls, *x, **k),
                                                                                          period=10 ** 9))
    p = T.PRESETS["cpu"].for_task(a.task)
    noop = T.noop_options(True, False if a.no_noop_targets else None, None, False, 0.0, True)
    if a.rms_eps is not None and a.rms_eps <= 0:
        raise SystemExit(f"--rms-eps must be > 0, got {a.rms_eps}")
    cfg = dataclasses.replace(p.ddqn, critic_gate=True, layer_norm=a.layer_norm, q_heads=a.q_heads,
                              x_dropout=a.x_dropout, dueling=a.dueling, **noop,
                              **({} if a.rms_eps is None else {"rms_eps": a.rms_eps}))
    if a.n_step > 1:  # n-step windows need a buffer that is a multiple of the env count
        cfg = dataclasses.replace(cfg, n_step=a.n_step, buffer_size=cfg.buffer_size // cfg.n_envs * cfg.n_envs)
    hp, _ = T._hp_grid(p.sweep, 1)
    if a.gamma is not None:
        hp = dataclasses.replace(hp, gamma=hp.gamma * 0 + a.gamma)
    if a.target_period is not None:
        if a.target_period < 1:
            raise SystemExit(f"--target-period must be >= 1, got {a.target_period}")
        hp = dataclasses.replace(hp, target_period=hp.target_period * 0 + a.target_period)
    out = {**runinfo.meta(), "command": " ".join(["python -m experiments.probe_concat", *(argv or sys.argv[1:])]),
           "reduced": True, "task": a.task, "ddqn": dataclasses.asdict(cfg), "runs": {}}
    for v in variants:
        tr, init, chunk, _ = T._compiled(a.task, cfg, "learned", "learned", a.skills, None, "",
                                         Probe(v, a.cpc_dir, a.scale))
        st = init(jax.random.split(jax.random.PRNGKey(0), 1), hp)
        rows, t0 = [], time.perf_counter()
        for c in range(a.chunks):
            st, m = chunk(st, hp)
            m = jax.device_get(m)
            rows.append({"chunk": c + 1, "train_success": float(m["successes"][0] / max(m["episodes"][0], 1)),
                         "q": float(m["q"][0]), "loss": float(m["loss"][0])})
            print(f"{v} chunk {c + 1}: train success {rows[-1]['train_success']:.2f}, mean Q {rows[-1]['q']:.3f}, "
                  f"loss {rows[-1]['loss']:.4f} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
        out["runs"][v] = rows
    if a.json:
        pathlib.Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(a.json).write_text(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
