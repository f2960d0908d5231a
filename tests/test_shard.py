"""Sharded over 4 forced host devices equals one device (subprocesses: the device count must be set before
JAX starts): the maze DDQN over runs and env groups, the A2C skill learner and the critic trainer over their
env batch, and the MPC scan over episodes."""

import os
import subprocess
import sys
import textwrap

import pytest

DDQN = textwrap.dedent("""
    import dataclasses, functools
    import jax, jax.numpy as jnp, numpy as np
    import envs.maze as M
    from vfs_jax import shard
    from vfs_jax.repr import OracleCritics
    from vfs_jax.rl.ddqn import DDQNConfig, Trainer, hparams
    from vfs_jax.skills import OraclePolicy, default_library

    assert len(jax.devices()) == 4, jax.devices()
    lib = default_library()
    cfg = DDQNConfig(n_envs=8, iters_per_chunk=5, buffer_size=128, batch_size=16, learning_starts=16,
                     hidden=(16, 16, 16), env_shards=2)
    env = M.make("MultiRoom-N2-S4")
    n = 3  # runs: padded to 4 on the 2 x 2 mesh

    def run(tr, vmap, keys, hp):
        ts = vmap(tr.init)(keys, hp)
        for _ in range(2):
            ts, m = vmap(tr.chunk)(ts, hp)
        return ts

    keys = jax.random.split(jax.random.PRNGKey(0), n)
    hp = jax.tree.map(lambda x: jnp.stack([x] * n), hparams(eps_decay_iters=3, target_period=2))
    one = jax.jit(functools.partial(run, Trainer(cfg, env, OracleCritics(lib), OraclePolicy(lib), lib), jax.vmap))(
        keys, hp)
    mesh = shard.mesh(4, envs=2)  # 2 devices along the runs, 2 along each run's env groups
    tr = Trainer(cfg, env, OracleCritics(lib), OraclePolicy(lib), lib, mesh=mesh)
    k4, h4 = shard.put(shard.pad(keys, n, mesh), mesh), shard.put(shard.pad(hp, n, mesh), mesh)
    four = jax.jit(functools.partial(run, tr, functools.partial(jax.vmap, spmd_axis_name=shard.AXIS)))(k4, h4)
    buf = four.buffer.data["z"]
    assert buf.shape[:2] == (4, 2) and len(buf.sharding.device_set) == 4, buf.sharding
    assert buf.sharding.shard_shape(buf.shape)[:2] == (2, 1), buf.sharding  # replay stays with its env group
    for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(four)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b)[:n], rtol=1e-5, atol=1e-6)
    print("SHARDED_OK", int(one.updates.sum()))
""")

SKILLS = textwrap.dedent("""
    import jax, jax.numpy as jnp, numpy as np
    from vfs_jax import shard
    from vfs_jax.mb import mpc
    from vfs_jax.mb.planners import PlannerConfig, make_plan
    from vfs_jax.rl.actor_critic import A2C, A2CConfig
    from vfs_jax.rl.policy_eval import CriticConfig, CriticTrainer
    from vfs_jax.repr.critics import LearnedCritics
    from vfs_jax.skills import OraclePolicy, default_library
    from vfs_jax.skills.learned import SkillNet, goto_ids
    from vfs_jax.skills.starts import StartSampler, filled

    assert len(jax.devices()) == 4, jax.devices()
    mesh = shard.mesh(4, envs=4)
    close = lambda a, b: jax.tree.map(lambda x, y: np.testing.assert_allclose(np.asarray(x), np.asarray(y),
                                                                               rtol=2e-5, atol=1e-6), a, b)
    lib = default_library()
    sampler = StartSampler(("KeyCorridorGoal-S3R3",), walkers=8, pool_size=32, size=7)
    starts = filled(sampler, jax.random.PRNGKey(0))
    outs = []
    for m in (None, mesh):
        a2c = A2C(A2CConfig(n_envs=8, updates_per_chunk=2), SkillNet(goto_ids(lib), tau=6), sampler, m)
        ts, met = jax.jit(a2c.chunk)(jax.jit(a2c.init)(jax.random.PRNGKey(1), starts))
        outs.append((ts.params, float(met["loss"])))
        if CRITICS:
            ct = CriticTrainer(CriticConfig(batch=8, updates_per_chunk=2), LearnedCritics(lib), OraclePolicy(lib),
                               sampler, m)
            cs, cm = jax.jit(ct.chunk)(jax.jit(ct.init)(jax.random.PRNGKey(2), starts))
            outs[-1] += (cs.params, float(cm["loss"]))
    close(outs[0], outs[1])

    # MPC over episodes: a toy walker whose skills move one cell
    moves = jnp.array([[1, 0], [-1, 0], [0, 1], [0, -1], [0, 0]], jnp.float32)
    goal = jnp.array([[3, 2], [-2, 3], [0, 0], [3, -2], [-1, -1], [1, 4], [2, 2], [0, 1]], jnp.float32)
    observe = lambda s: (s, jnp.ones((s.shape[0], 5), bool))
    step = lambda s, o: (s + jnp.where((o >= 0)[:, None], moves[jnp.maximum(o, 0)], 0.0), None)
    reached = lambda s: jnp.all(s == goal, -1)
    plan = jax.vmap(make_plan(PlannerConfig("cem", candidates=40, horizon=7, iterations=3, cost="sum"),
                              lambda p, x, o: x + p[o]), in_axes=(None, 0, 0, 0, 0))
    res = []
    for m in (None, mesh):
        start, g = jnp.zeros((8, 2)), goal
        if m is not None:
            start, g = shard.put_envs(start, m), shard.put_envs(g, m)
        end, eps = jax.jit(mpc.make_scan(plan, observe, step, reached, 12, m))(moves, start, g, jax.random.PRNGKey(3))
        res.append((end, eps.skills, eps.success))
    assert len(res[1][0].sharding.device_set) == 4
    close(res[0], res[1])
    assert bool(res[0][2].all())
    print("SHARDED_OK", outs[0][1])
""")


def _run(script):
    flags = (os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    env = {**os.environ, "XLA_FLAGS": flags, "JAX_PLATFORMS": "cpu"}
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=600,
                         cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert "SHARDED_OK" in out.stdout, out.stdout[-2000:] + out.stderr[-4000:]
    return out.stdout.split("SHARDED_OK")[1].split()[0]


def test_ddqn_runs_and_env_groups_sharded_equal_one_device():
    assert int(_run(DDQN)) > 0  # the runs did learn (updates happened)


@pytest.mark.slow  # CI shards the DDQN (above); ~70 s
def test_a2c_and_mpc_sharded_over_envs_equal_one_device():
    assert float(_run("CRITICS = False" + SKILLS)) > 0


@pytest.mark.slow
def test_critic_trainer_sharded_over_envs_equals_one_device():
    assert float(_run("CRITICS = True" + SKILLS)) > 0
