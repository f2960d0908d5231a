"""A trained skill library on disk: the GoTo policies' params, the critics' params and the critics'
three-way thresholds fitted on training states, in one orbax checkpoint (`<dir>/skills`).

What every consumer of learned skills needs (the maze DDQN, the sufficiency check, the benchmarks)
comes from `load_skills`, so none of them depends on how the skills were trained.
"""

import json
import pathlib
from dataclasses import dataclass

import jax
import numpy as np

from vfs_jax.repr.critics import LearnedCritics
from vfs_jax.skills.learned import LearnedPolicy, SkillNet, goto_ids
from vfs_jax.skills.library import default_library


@dataclass(frozen=True, eq=False)
class LearnedSkills:
    policy: LearnedPolicy  # learned GoTo, oracle for the given skills; params bound
    critics: LearnedCritics
    critic_params: dict
    lo: np.ndarray  # float32[k]: V <= lo reads "not runnable"
    hi: np.ndarray  # float32[k]: V >= hi reads "achieved"

    @property
    def thresholds(self):
        return self.lo, self.hi

    def embed(self):
        """(embed, params): the critics as the `Embed` the learners take."""
        return self.critics, self.critic_params


OPTIONS = "critics.json"  # the critics' construction options (beside the checkpoint; absent: the defaults)


# The LearnedCritics fields critics.json keeps, with what a folder written before each one existed holds
BEFORE_OPTIONS = {"passable": "learned", "achieved": "any", "colour_match": False, "per_skill": False, "hidden": 32}


def save_skills(out, goto_params, critics: LearnedCritics, critic_params, lo, hi) -> pathlib.Path:
    """Write the networks, the thresholds and `critics`' construction options (`BEFORE_OPTIONS`' fields)."""
    import orbax.checkpoint as ocp

    path = (pathlib.Path(out) / "skills").resolve()
    opts = {f: getattr(critics, f) for f in BEFORE_OPTIONS}
    (pathlib.Path(out) / OPTIONS).write_text(json.dumps(opts))
    tree = {"goto": goto_params, "critics": critic_params,
            "thresholds": {"lo": np.asarray(lo, np.float32), "hi": np.asarray(hi, np.float32)}}
    with ocp.StandardCheckpointer() as ck:
        ck.save(path, tree, force=True)
    return path


def load_skills(out, shared: bool = True) -> LearnedSkills:
    """The `LearnedSkills` of a `train_skills --out` folder; a clear error when it is missing or was
    written by another version of the networks."""
    import orbax.checkpoint as ocp

    path = (pathlib.Path(out) / "skills").resolve()
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: run `python -m experiments.train_skills --out {out}` first")
    lib = default_library()
    opts = pathlib.Path(out) / OPTIONS
    opt = json.loads(opts.read_text()) if opts.exists() else {}
    # folders written before an option existed hold critics trained without it: "learned", "any"
    net = SkillNet(goto_ids(lib), shared=shared)
    critics = LearnedCritics(lib, **{f: opt.get(f, old) for f, old in BEFORE_OPTIONS.items()})
    k = len(lib)
    abstract = {"goto": net.init(jax.random.PRNGKey(0)), "critics": critics.init(jax.random.PRNGKey(0)),
                "thresholds": {"lo": np.zeros(k, np.float32), "hi": np.zeros(k, np.float32)}}
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, abstract)
    try:
        with ocp.StandardCheckpointer() as ck:
            p = ck.restore(path, abstract)
    except Exception as e:  # noqa: BLE001 - orbax raises several types for a mismatched tree
        raise ValueError(f"{path} does not hold this version's skill networks ({type(e).__name__}: "
                         f"{str(e)[:200]}); retrain with `python -m experiments.train_skills --out {out}`") from e
    th = p["thresholds"]
    return LearnedSkills(LearnedPolicy(lib, net, p["goto"]), critics, p["critics"],
                         np.asarray(th["lo"]), np.asarray(th["hi"]))
