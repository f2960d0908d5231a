"""When to end a task's training early: its learning curve has reached a plateau.

Why: on the easier maze tasks every seed reaches its ceiling long before the preset's last chunk (MultiRoom-N2-S4
at chunk 4 of 20, MultiRoom-N6 at 22 of 40 in results/maze/s24), and the chunks after it are a large part of the
`cpu` preset's time (the rule saved about 27 minutes over seven tasks in session 26, results/maze/s26). The rule
reads only the learning-curve evaluations (their own layouts, never the test or validation ones) and counts only
those taken once epsilon has reached its final value, so a run that succeeds only while exploring is not stopped.
"""

from dataclasses import dataclass

from vfs_jax.checks import positive_ints


@dataclass(frozen=True)
class Plateau:
    """Stop once the last `patience` learning-curve evaluations after epsilon's decay each read every run's
    success at or above `success` (all runs of a vmapped call stop together)."""

    success: float = 0.95
    patience: int = 3

    def __post_init__(self):
        if not 0.0 <= self.success <= 1.0:
            raise ValueError(f"Plateau.success must be in [0, 1], got {self.success!r}")
        positive_ints(self, "patience")

    def reached(self, history: list[dict], first_chunk: int) -> bool:
        """`history`: the training records (`chunk`, and `eval_success` per run where a curve evaluation ran);
        `first_chunk`: the first chunk whose evaluation counts (the one at which epsilon has decayed)."""
        evals = [h["eval_success"] for h in history if "eval_success" in h and h["chunk"] >= first_chunk]
        return len(evals) >= self.patience and all(min(e) >= self.success for e in evals[-self.patience:])

    @staticmethod
    def parse(text: str) -> "Plateau | None":
        """`SUCCESS:PATIENCE` (e.g. `0.95:3`), or `off` for None."""
        if text == "off":
            return None
        parts = text.split(":")
        try:
            success, patience = (float(parts[0]), int(parts[1])) if len(parts) == 2 else (None, None)
        except ValueError:
            success = None
        if success is None:
            raise ValueError(f"--stop must be SUCCESS:PATIENCE (e.g. 0.95:3) or off, got {text!r}")
        return Plateau(success, patience)
