"""What the maze DDQN reads (`train_maze --repr`, `--repr-dim`): Z(s) (`vfs`), a baseline encoder trained
offline (`ae`, `cpc`) or with the DDQN (`raw`, `vae`, `curl`), or Z(s) beside one (`vfs+raw`, `vfs+ae`,
`vfs+vae`, `vfs+cpc`: the appendix's combinations), at the paper's 13-d or a multiple of it (the
appendix's embedding-size ablation). One place names them, their results sub-folders, their default
tasks on the CPU and how each becomes an `embed(params, obs)` for the one DDQN loop.
"""

import dataclasses
import functools
import pathlib

OFFLINE, ONLINE = ("ae", "cpc"), ("raw", "vae", "curl")  # baselines trained before the DDQN / with it
BASELINES = OFFLINE + ONLINE
COMBOS = tuple(f"vfs+{x}" for x in ("raw", "ae", "vae", "cpc"))  # the appendix's VFS + X rows
REPRS = ("vfs",) + BASELINES + COMBOS
DIM = 13  # the paper's maze embedding (1x)
# The cpu preset's tasks of each kind of row (issue 17): one seed x the sweep, so every baseline fits the CPU's
# hours. The goal-square KeyCorridors stand for the paper's KC columns (KeyCorridorGoal-S6R3 is Table 2's source).
BASELINE_TASKS = ("MultiRoom-N2-S4", "MultiRoom-N4-S5", "MultiRoom-N6", "MultiRoom-N10-S4", "KeyCorridorGoal-S3R3",
                  "KeyCorridorGoal-S6R3")
COMBO_TASKS = ("MultiRoom-N4-S5", "MultiRoom-N10-S4", "KeyCorridorGoal-S3R3", "KeyCorridorGoal-S6R3")  # the SPL table's
ABLATION_TASKS = ("MultiRoom-N10-S4", "KeyCorridorGoal-S6R3")
PAPER_NAMES = {"vfs": "VFS", "ae": "AE", "cpc": "CPC", "raw": "Raw Observations", "vae": "VAE (online)",
               "curl": "CURL (online)", "vfs+raw": "VFS + Raw", "vfs+ae": "VFS + AE", "vfs+vae": "VFS + VAE",
               "vfs+cpc": "VFS + CPC"}


@dataclasses.dataclass(frozen=True)
class Repr:
    """One `--repr` choice at one embedding size (`dim`, of the baseline part; Z(s) is always 13-d); `standardize`:
    an offline encoder's codes read standardized by their training-data mean and std (`--standardize-codes`)."""

    name: str = "vfs"
    dim: int = DIM
    standardize: bool = False

    def __post_init__(self):
        if self.name not in REPRS:
            raise ValueError(f"--repr must be one of {', '.join(REPRS)}; got {self.name!r}")
        if self.dim < 1:
            raise ValueError(f"--repr-dim must be >= 1, got {self.dim}")
        if self.dim != DIM and self.name == "vfs":
            raise ValueError("--repr-dim applies to a baseline encoder; Z(s) has one value per skill (13)")
        if self.standardize and not self.offline:
            offline = ", ".join(r for r in REPRS if r.split("+")[-1] in OFFLINE)
            raise ValueError(f"--standardize-codes applies to an offline encoder's codes (--repr {offline}); "
                             f"got --repr {self.name}")

    @classmethod
    def of(cls, meta: dict) -> "Repr":
        """The choice a results file's meta records ("repr", "repr_dim", "repr_standardize"; absent: the default)."""
        return cls(meta.get("repr", "vfs"), meta.get("repr_dim", DIM), bool(meta.get("repr_standardize")))

    @property
    def base(self) -> str:
        """The baseline part ('ae' of 'vfs+ae'), or 'vfs'."""
        return self.name.split("+")[-1]

    @property
    def with_z(self) -> bool:
        """Whether Z(s) is part of what the DDQN reads (vfs and the combinations)."""
        return self.name.startswith("vfs")

    @property
    def input_has_z(self) -> bool:
        """Whether the replay holds Z(s) itself (VFS, VFS + a frozen encoder), so the critic gate reads it there;
        for the others the gate reads the skills' critics apart (`Trainer.critics`)."""
        return self.with_z and not self.online

    @property
    def offline(self) -> bool:
        return self.base in OFFLINE

    @property
    def online(self) -> bool:
        return self.base in ONLINE

    def sub(self, critics: str, policies: str) -> str:
        """The results / checkpoint sub-folder: '' for the oracle VFS, 'learned' or 'critics-<c>_policies-<p>'
        for other VFS rows; '<base>[_<dim>]' for a baseline, with '_learned' (learned policies gated by the learned
        critics), '_critics-learned' (oracle policies, learned gate) or '_learned-policies' (learned policies without
        the gate, the rows before session 36); 'vfs_<base>[_<dim>]' plus the VFS row's own suffix for a combination;
        '_std' after the size with standardized codes."""
        size = ("" if self.dim == DIM else f"_{self.dim}") + ("_std" if self.standardize else "")
        if self.with_z:
            if (critics, policies) == ("oracle", "oracle"):
                vfs = ""
            elif (critics, policies) == ("learned", "learned"):
                vfs = "learned"
            else:
                vfs = f"critics-{critics}_policies-{policies}"
            if self.name == "vfs":
                return vfs
            return f"vfs_{self.base}{size}" + (f"_{vfs}" if vfs else "")
        if critics == "learned":
            return self.base + size + ("_learned" if policies == "learned" else "_critics-learned")
        return self.base + size + ("_learned-policies" if policies == "learned" else "")

    @property
    def codes_label(self) -> str:
        """', standardized codes' where they are (for the tables' labels), else ''."""
        return ", standardized codes" if self.standardize else ""

    def paper_row(self) -> str:
        """The paper's row name (Table 1 / the SPL table / the size ablation's '(2x)' rows)."""
        name = PAPER_NAMES[self.name]
        if self.dim == DIM:
            return name
        return f"{name.replace(' (online)', '')} ({self.dim / DIM:g}x)"

    def default_tasks(self, preset_tasks: tuple[str, ...], preset: str) -> tuple[str, ...]:
        """The tasks a cpu-preset call trains when --tasks is not given."""
        if preset != "cpu" or self.name == "vfs":
            return preset_tasks
        if self.dim != DIM:
            return ABLATION_TASKS
        return COMBO_TASKS if self.with_z else BASELINE_TASKS

    def encoder_dir(self, preset: str, given: str | None) -> str:
        """The train_repr folder of an offline encoder: `given`, or train_repr's default for the preset."""
        from experiments import train_repr

        return str(pathlib.Path(given) if given else train_repr.default_out(self.base, preset, self.dim))

    def build(self, z_embed, z_params, repr_dir: str = ""):
        """(embed, embed_params) for the `Trainer`: Z(s) itself, the encoder, or `Concat` of both."""
        from vfs_jax.repr.encoders import Concat

        if self.name == "vfs":
            return z_embed, z_params
        if self.offline:
            _, x, x_params = load_encoder(repr_dir, self.standardize)
        else:
            from vfs_jax.repr.online import OnlineEncoder

            x, x_params = OnlineEncoder(self.base, self.dim), ()
        if not self.with_z:
            return x, x_params
        if self.online:  # the DDQN trains x's params; Z's stay fixed inside the embedding
            return Concat(z_embed, x, z_params=z_params), ()
        return Concat(z_embed, x), (z_params, x_params)


VFS = Repr()


@functools.lru_cache(maxsize=None)
def load_encoder(repr_dir: str, standardize: bool = False):
    from vfs_jax.repr.baselines import load_encoder as load

    return load(repr_dir, standardize)
