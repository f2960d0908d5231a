"""Table-top skill-transition data: chained trajectories of random valid skills, written as shards.

From a random scene, each trajectory runs `chain` random valid MoveANearB skills in a row, so states
where relations already hold (the states an MPC visits) are common, unlike in single skills from fresh
scenes. Every step records the camera image before and after (the one camera, `Env.render`), the skill,
its success, control steps and value, and the privileged state (`vfs_jax.data.shards` has the format).

Backends: "c" runs the skills on C MuJoCo (`envs.manip.cskill.CSkillStep`, the CPU path: a host loop over
the chain, the physics on host threads); "mjx" runs the whole chain in one jitted `lax.scan` (the path on
an accelerator). Shard i depends only on (seed, i), so a collector that stops resumes to the same data.
"""

import dataclasses
import sys

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

import envs.manip as manip
from envs.manip import skills as mskills
from envs.manip.cskill import CSkillStep
from vfs_jax import checks, shard
from vfs_jax.data import shards as S
from vfs_jax.run import write_json

BACKENDS = ("c", "mjx")


@dataclasses.dataclass(frozen=True)
class CollectConfig:
    task: str = "Tabletop-O5"
    backend: str = "c"
    trajectories: int = 64  # per shard
    chain: int = 16  # skills per trajectory
    shards: int = 98  # 98 x 64 x 16 = 100,352 transitions
    seed: int = 0
    gamma: float = mskills.GAMMA

    def __post_init__(self):
        if self.task not in manip.NAMES:
            raise ValueError(f"CollectConfig.task must be one of {manip.NAMES}, got {self.task!r}")
        if self.backend not in BACKENDS:
            raise ValueError(f"CollectConfig.backend must be one of {BACKENDS}, got {self.backend!r}")
        checks.positive_ints(self, "trajectories", "chain", "shards")
        if not 0 < self.gamma <= 1:
            raise ValueError(f"CollectConfig.gamma must be in (0, 1], got {self.gamma}")

    @property
    def transitions(self) -> int:
        return self.shards * self.trajectories * self.chain


class Collector:
    def __init__(self, cfg: CollectConfig, threads: int | None = None, devices: int | None = None):
        """`threads`: host threads of the C backend; `devices`: local devices the MJX backend splits a shard's
        trajectories over (default all; the data do not depend on it)."""
        self.cfg = cfg
        self.env = env = manip.make(cfg.task)
        n_dev = len(jax.local_devices()) if devices is None else devices
        split = shard.env_devices(n_dev, cfg.trajectories)
        self.mesh = shard.mesh(n_dev, envs=split) if cfg.backend == "mjx" and split > 1 else None

        def observe(s):
            rgb, depth = env.render(s)
            mm = jnp.clip(jnp.round(depth * 1000.0), 0, 65535).astype(jnp.uint16)
            return rgb, mm, env.observe(s).vector(), mskills.closed_form_values(env.physics, s, cfg.gamma)

        def pick(key, s):
            return mskills.random_valid_skill(key, s.present)

        self._reset = jax.jit(jax.vmap(env.reset))
        self._observe = jax.jit(jax.vmap(observe))
        self._pick = jax.jit(jax.vmap(pick))
        self._value = jax.jit(lambda info: mskills.value(info, cfg.gamma))
        if cfg.backend == "c":
            self._c = CSkillStep(env, threads)
        else:
            def chain(states, keys):
                def body(s, k):
                    o = observe_b(s)
                    skill = jax.vmap(pick)(jax.random.split(k, s.present.shape[0]), s)
                    s2, info = jax.vmap(env.step)(s, skill)
                    return shard.constrain(s2, self.mesh), (o, skill, info)

                observe_b = jax.vmap(observe)
                end, (obs, skill, info) = jax.lax.scan(body, states, keys)
                return end, obs, skill, info, observe_b(end)

            self._chain = jax.jit(chain)

    def shard(self, i: int) -> dict:
        """The arrays of shard i (`shards.KEYS`)."""
        c = self.cfg
        key = jax.random.fold_in(jax.random.PRNGKey(c.seed), i)
        k_reset, k_chain = jax.random.split(key)
        reset_keys = jax.random.split(k_reset, c.trajectories)
        states = self._reset(reset_keys if self.mesh is None else shard.put_envs(reset_keys, self.mesh))
        keys = jax.random.split(k_chain, c.chain)
        if c.backend == "mjx":
            _, obs, skill, info, last = self._chain(states, keys)
            obs = [jnp.concatenate([o, l[None]], 0) for o, l in zip(obs, last, strict=True)]  # [L+1, B, ...]
            rows = {"skill": skill, "success": info.success, "steps": info.steps, "value": self._value(info)}
            rows = {k: np.swapaxes(np.asarray(v), 0, 1) for k, v in rows.items()}
            obs = [np.swapaxes(np.asarray(o), 0, 1) for o in obs]
        else:
            seq, rows = [], {"skill": [], "success": [], "steps": [], "value": []}
            for k in keys:
                seq.append(self._observe(states))
                skill = self._pick(jax.random.split(k, c.trajectories), states)
                states, info = self._c(states, skill)
                for name, v in (("skill", skill), ("success", info.success), ("steps", info.steps),
                                ("value", self._value(info))):
                    rows[name].append(np.asarray(v))
            seq.append(self._observe(states))
            rows = {k: np.stack(v, 1) for k, v in rows.items()}
            obs = [np.stack([np.asarray(s[j]) for s in seq], 1) for j in range(4)]
        return {"rgb": obs[0], "depth": obs[1], "state": obs[2], "closed": obs[3], **rows}

    def run(self, folder, progress: bool = True) -> dict:
        """Write shards 0..shards-1 into `folder`, resuming after the last complete one. Refuses a folder
        collected with another config. Returns the manifest."""
        manifest = {"config": dataclasses.asdict(self.cfg), "format": "vfs_jax.data.shards"}
        old = S.read_manifest(folder)
        if old is not None and old.get("config") != manifest["config"]:
            diff = sorted(k for k in manifest["config"] if old["config"].get(k) != manifest["config"][k])
            raise ValueError(f"{folder} holds shards of another collector config (differs in {diff}); "
                             "choose another folder or delete it")
        write_json(f"{folder}/manifest.json", {**(old or {}), **manifest})
        start = S.complete_shards(folder)
        bar = tqdm(range(start, self.cfg.shards), initial=start, total=self.cfg.shards, file=sys.stderr,
                   desc=f"collect {self.cfg.task} ({self.cfg.backend})", disable=not progress)
        for i in bar:
            arr = self.shard(i)
            S.write_shard(folder, i, arr)
            bar.set_postfix(success=f"{arr['success'].mean():.3f}", held=f"{(arr['steps'] == 0).mean():.2f}")
        bar.close()
        return manifest
