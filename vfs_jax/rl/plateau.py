"""When to end a task's training early: its learning curve has reached a plateau.

Why: on the easier maze tasks every seed reaches its ceiling long before the preset's last chunk (MultiRoom-N2-S4
at chunk 4 of 20, MultiRoom-N6 at 22 of 40 in results/maze/s24), and the chunks after it are a large part of the
`cpu` preset's time (the rule saved about 27 minutes over seven tasks in session 26, results/maze/s26). The rule
reads only the learning-curve evaluations (their own layouts, never the test or validation ones) and counts only
those taken once epsilon has reached its final value, so a run that succeeds only while exploring is not stopped.
With a sweep (several configs x seeds in one call), scope "config" ends the call once the seeds of any one config
hold: the configs still short of it would lose the validation to that one anyway (in the full preset's 4-config
sweep on one H100 the lr 2.5e-4 configs never held on any task, so scope "all" never ended a task early;
results/gpu_s30).
"""

from dataclasses import dataclass

import numpy as np

from vfs_jax.checks import positive_ints

SCOPES = ("all", "config")


@dataclass(frozen=True)
class Plateau:
    """Stop once the last `patience` learning-curve evaluations after epsilon's decay each read success at or
    above `success` for every run (`scope` "all") or for every run of some one config ("config"); all runs of a
    vmapped call stop together."""

    success: float = 0.95
    patience: int = 3
    scope: str = "all"

    def __post_init__(self):
        if not 0.0 <= self.success <= 1.0:
            raise ValueError(f"Plateau.success must be in [0, 1], got {self.success!r}")
        positive_ints(self, "patience")
        if self.scope not in SCOPES:
            raise ValueError(f"Plateau.scope must be one of {SCOPES}, got {self.scope!r}")

    def reached(self, history: list[dict], first_chunk: int, config_of_run=None) -> bool:
        """`history`: the training records (`chunk`, and `eval_success` per run where a curve evaluation ran);
        `first_chunk`: the first chunk whose evaluation counts (the one at which epsilon has decayed);
        `config_of_run`: each run's config index (scope "config"; None: one config)."""
        evals = [h["eval_success"] for h in history if "eval_success" in h and h["chunk"] >= first_chunk]
        if len(evals) < self.patience:
            return False
        held = np.asarray(evals[-self.patience:]) >= self.success  # [patience, runs]
        if self.scope == "all" or config_of_run is None:
            return bool(held.all())
        cfg = np.asarray(config_of_run)[: held.shape[1]]
        return any(held[:, cfg == c].all() for c in np.unique(cfg))

    @staticmethod
    def parse(text: str) -> "Plateau | None":
        """`SUCCESS:PATIENCE[:SCOPE]` (e.g. `0.95:3`, `0.95:3:config`), or `off` for None."""
        if text == "off":
            return None
        parts = text.split(":")
        try:
            success, patience = (float(parts[0]), int(parts[1])) if len(parts) in (2, 3) else (None, None)
        except ValueError:
            success = None
        if success is None or (len(parts) == 3 and parts[2] not in SCOPES):
            raise ValueError(f"--stop must be SUCCESS:PATIENCE[:SCOPE] (e.g. 0.95:3 or 0.95:3:config; SCOPE one of "
                             f"{', '.join(SCOPES)}) or off, got {text!r}")
        return Plateau(success, patience, *parts[2:])
