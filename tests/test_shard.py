"""Runs spread over 4 forced host devices equal the single-device runs (a subprocess: the device count
must be set before JAX starts)."""

import os
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import jax, jax.numpy as jnp, numpy as np
    import envs.maze as M
    from vfs_jax import shard
    from vfs_jax.repr import OracleCritics
    from vfs_jax.rl.ddqn import DDQNConfig, Trainer, hparams
    from vfs_jax.skills import OraclePolicy, default_library

    assert len(jax.devices()) == 4, jax.devices()
    lib = default_library()
    cfg = DDQNConfig(n_envs=8, iters_per_chunk=5, buffer_size=128, batch_size=16, learning_starts=16,
                     hidden=(16, 16, 16))
    tr = Trainer(cfg, M.make("MultiRoom-N2-S4"), OracleCritics(lib), OraclePolicy(lib), lib)
    n = 3
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    hp = jax.tree.map(lambda x: jnp.stack([x] * n), hparams(eps_decay_iters=3, target_period=2))

    def run(keys, hp):
        ts = jax.vmap(tr.init)(keys, hp)
        for _ in range(2):
            ts, m = jax.vmap(tr.chunk)(ts, hp)
        return ts

    one = jax.jit(run)(keys, hp)
    mesh = shard.mesh(4)
    k4, h4 = shard.put(shard.pad(keys, n, mesh), mesh), shard.put(shard.pad(hp, n, mesh), mesh)
    four = jax.jit(run)(k4, h4)
    assert len(four.params["params"]["Dense_0"]["kernel"].sharding.device_set) == 4
    for a, b in zip(jax.tree.leaves(one), jax.tree.leaves(four)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b)[:n], rtol=1e-5, atol=1e-6)
    print("SHARDED_OK", int(one.updates.sum()))
""")


def test_runs_sharded_over_four_devices_equal_one_device():
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4", "JAX_PLATFORMS": "cpu"}
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=600,
                         cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert "SHARDED_OK" in out.stdout, out.stdout[-2000:] + out.stderr[-4000:]
    assert int(out.stdout.split("SHARDED_OK")[1].split()[0]) > 0  # the runs did learn (updates happened)
