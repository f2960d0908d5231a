"""MoveANearB on C MuJoCo: the CPU path of the skill step (issue "Table-top value functions", part 2).

On the CPU, MJX runs a skill ~30x slower than C MuJoCo does on one thread. Here the skill is planned in
JAX exactly as `skills.execute` plans it (`skills.begin`, `control_actions`, jitted and vmapped), its 14
control steps run open loop on C MuJoCo (`reference.step`, a thread per core: `mj_step` releases the
GIL), the suction cup switches with `core.grip` (the same code as MJX, read through
`reference.KinematicsView`), and the end state comes back as a `core.State` (qpos, qvel, controls, weld;
the kinematics recomputed by `mjx.kinematics`), so `skills.finish`, the camera and MJX continue from it.
The outcome agrees with MJX's within float tolerance (float64 C against float32 MJX; tested).
"""

import copy
import functools
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from envs.manip import core, reference, skills


class CSkillStep:
    """`step(states, skill_ids) -> (states, SkillInfo)` over a batch (leading axis), like
    `jax.vmap(env.step)` but with the physics on C MuJoCo in `threads` host threads (default: the cores)."""

    def __init__(self, env, threads: int | None = None):
        self.env, self.phys = env, env.physics
        self.threads = threads or os.cpu_count() or 1
        if self.threads < 1:
            raise ValueError(f"CSkillStep: threads must be >= 1, got {threads}")
        self._pool = ThreadPoolExecutor(self.threads)
        self._local = threading.local()
        ph = self.phys

        def plan(state, skill):
            bg = skills.begin(ph, state, skill)
            return bg, skills.control_actions(ph, state, bg.a, bg.b)

        self._plan = jax.jit(jax.vmap(plan))
        self._grip = jax.jit(functools.partial(core.grip, ph))
        self._absorb = jax.jit(jax.vmap(self._absorb_one))
        self._finish = jax.jit(jax.vmap(functools.partial(skills.finish, ph)))

    def _absorb_one(self, state, qpos, qvel, ctrl, time, weld, held, steps):
        data = state.data.replace(qpos=qpos, qvel=qvel, ctrl=ctrl, time=time,
                                  eq_active=jnp.arange(core.N_OBJECTS) == held)
        data = mjx.kinematics(self.phys.mx, data)
        return state.replace(data=data, weld=weld, held=held, steps=steps)

    def _model(self) -> mujoco.MjModel:
        m = getattr(self._local, "model", None)
        if m is None:
            m = self._local.model = copy.copy(self.phys.model)
        return m

    def _run(self, start: dict, actions: np.ndarray, after=None) -> dict:
        """The 14 control steps of one skill on C MuJoCo from one state's numpy fields; `after(m, d)`, if
        given, runs after every physics step (e.g. to render a frame)."""
        m = self._model()
        m.eq_data[:] = start["weld"]
        d = mujoco.MjData(m)
        for f in ("qpos", "qvel", "ctrl", "qacc_warmstart"):
            getattr(d, f)[:] = start[f]
        d.time = float(start["time"])
        held, weld = int(start["held"]), np.array(start["weld"], np.float32)
        d.eq_active[:] = np.arange(core.N_OBJECTS) == held
        mujoco.mj_forward(m, d)
        held_seq = np.empty(len(actions), np.int32)
        for t, act in enumerate(actions):
            on = bool(act[7] > 0.5)
            if on and held < 0:  # the only case where the cup can grip: ask the shared code
                h, w = self._grip(reference.KinematicsView.of(d), start["present"], np.int32(held), True, weld)
                held, weld = int(h), np.asarray(w)
                m.eq_data[:] = weld
            elif not on:
                held = -1
            d.eq_active[:] = np.arange(core.N_OBJECTS) == held
            reference.step(m, d, np.asarray(act, np.float64), self.phys.substeps,
                           None if after is None else (lambda _i: after(m, d)))
            held_seq[t] = held
        return {"qpos": d.qpos.copy(), "qvel": d.qvel.copy(), "ctrl": d.ctrl.copy(), "time": d.time,
                "weld": weld, "held": held, "held_seq": held_seq}

    def __call__(self, states: core.State, skill_ids, after=None) -> tuple[core.State, skills.SkillInfo]:
        """`after(model, data)` (optional) runs after every physics step of every skill, on its thread."""
        skill_ids = jnp.asarray(skill_ids, jnp.int32)
        n = skill_ids.shape[0]
        bg, actions = self._plan(states, skill_ids)
        host = jax.device_get({"qpos": states.data.qpos, "qvel": states.data.qvel, "ctrl": states.data.ctrl,
                               "qacc_warmstart": states.data.qacc_warmstart, "time": states.data.time,
                               "weld": states.weld, "held": states.held, "present": states.present,
                               "ran": bg.ran, "actions": actions})
        one = lambda i: {k: v[i] for k, v in host.items()}
        runs = list(self._pool.map(lambda i: self._run(one(i), host["actions"][i], after) if host["ran"][i] else None,
                                   range(n)))
        keep = lambda i, k: runs[i][k] if runs[i] is not None else host[k][i]
        cols = {k: np.stack([keep(i, k) for i in range(n)]) for k in ("qpos", "qvel", "ctrl", "time", "weld", "held")}
        held_seq = np.stack([r["held_seq"] if r is not None else np.full(skills.CONTROL_STEPS, -1, np.int32)
                             for r in runs])
        dt = states.data.qpos.dtype
        steps = np.asarray(states.steps) + np.where(host["ran"], skills.CONTROL_STEPS, 0)
        end = self._absorb(states, cols["qpos"].astype(dt), cols["qvel"].astype(dt), cols["ctrl"].astype(dt),
                           cols["time"].astype(dt), cols["weld"].astype(np.float32), cols["held"].astype(np.int32),
                           steps.astype(np.int32))
        return self._finish(states, end, jnp.asarray(held_seq), bg)
