"""Markdown tables and learning-curve figures for `experiments.train_maze` (ours beside the paper's)."""

import json
import pathlib
import sys

import numpy as np

from experiments import runinfo
from vfs_jax.run import write_json

RMS_EPS = 0.01  # DDQNConfig.rms_eps of every preset (DQN's), and of every table written before the key existed

ROOT = pathlib.Path(__file__).resolve().parents[1]
CEILINGS = (ROOT / "docs" / "oracle_ceiling_cpu.json", ROOT / "docs" / "oracle_ceiling_goal_cpu.json")  # oracle_ceiling


PARTIAL = " PARTIAL: written while the run went on; tasks not listed had not finished."
NOOP_EVAL = "eps_0.0_after_noop"  # a row's greedy evaluation with a random skill after a no-op (as it trained)
NOOP_HEAD = "greedy, random skill after a no-op: success (SPL)"


def _noop_columns(rows):
    """(header suffix, separator suffix, row -> cell suffix) of the no-op rule's column: empty where no row has it."""
    if not any(NOOP_EVAL in r for r in rows.values()):
        return "", "", lambda r: ""
    cell = lambda r: f" {_fmt(r[NOOP_EVAL])} ({r[NOOP_EVAL]['spl']:.2f}) |" if NOOP_EVAL in r else "  |"
    return f" {NOOP_HEAD} |", "---|", cell


def _fmt(r):
    lo, hi = r["ci95"]
    return f"{r['success']:.2f} [{lo:.2f}, {hi:.2f}]"


def _header(meta):
    return (f"Command: `{meta['command']}`; preset `{meta['preset']}`"
            f"{' (REDUCED: fewer steps than the paper scale)' if meta['reduced'] else ''}; device "
            f"{runinfo.device_label(meta)}; commit {meta['commit']}; {meta['date']}; wall "
            f"{meta.get('wall_s', 0) / 60:.1f} min"
            + (f" after {meta['skills_train_s'] / 60:.1f} min training the skills in the same call (end to end "
               f"{(meta['skills_train_s'] + meta.get('wall_s', 0)) / 60:.1f} min)"
               if meta.get("skills_train_s") else "")
            + "; "
            + (f"representation `{meta['repr']}` ({meta.get('repr_dim', 13)}-d)" if meta.get("repr", "vfs") != "vfs"
               else f"critics `{meta['critics']}`")
            + f", policies `{meta['policies']}`."
            f"{PARTIAL if meta.get('partial') else ''}"
            "\n\n")


def _earlier(meta, rows) -> str:
    """A note naming the rows an earlier call wrote (`train_maze.earlier_rows`), with their commit and command."""
    old = {t: r["run"] for t, r in rows.items() if r.get("run", {}).get("command") not in (None, meta["command"])}
    if not old:
        return ""
    rule = lambda r: ("" if r.get("explore_noop", False) == meta.get("explore_noop", False) else
                      f" ({'with' if r.get('explore_noop') else 'without'} the random skill after a no-op)")
    here = runinfo.device_label(meta)
    dev = lambda r: f", on {r['device']}" if r.get("device") not in (None, here) else ""
    return "\nRows from earlier calls (merged, same preset and skills): " + "; ".join(
        f"{t}: commit {r['commit']}, {r['date']}{dev(r)}, `{r['command']}`{rule(r)}" for t, r in old.items()) + ".\n"


def _repr(meta):
    from experiments.maze_reprs import Repr

    return Repr.of(meta)


def paper_row(meta) -> str:
    """The paper's row to show beside ours: VFS, a baseline's, a VFS + X combination or a size ablation's."""
    return _repr(meta).paper_row()


def paper_value(paper, key: str, row: str, col: str):
    """The paper's number in table `key` (a key of paper_tables.json) at (row, col), or None where it has none."""
    t = paper[key]
    return t["rows"][row][t["columns"].index(col)] if row in t["rows"] and col in t["columns"] else None


def baseline_skills(meta) -> str:
    """What a baseline without Z(s) ran: '<p> policies', and which critics gated them (since session 36)."""
    gate = f", gated by the {meta.get('critics', 'oracle')} critics" if meta.get("critic_gate") else ""
    return f"{meta.get('policies', 'oracle')} policies{gate}"


def vfs_label(meta) -> str:
    """What Z(s) and the skills were: the oracle VFS, which parts were learned, or a baseline encoder."""
    c, p = meta.get("critics", "oracle"), meta.get("policies", "oracle")
    rep = _repr(meta)
    vfs = "oracle VFS" if (c, p) == ("oracle", "oracle") else f"{c} critics, {p} policies"
    if rep.with_z and rep.name != "vfs":
        return f"{paper_row(meta)} embedding{rep.codes_label} ({vfs})"
    if rep.name != "vfs":
        return f"{paper_row(meta)} embedding{rep.codes_label}, {baseline_skills(meta)}"
    return vfs


def row_note(meta) -> str:
    """One sentence on what this row's DDQN read and where it came from (and the action-mask ablation)."""
    note = _row_note(meta)
    if meta.get("action_mask"):
        note += (" Ablation: the policy acts and bootstraps only over skills whose critic value is above its "
                 "not-runnable threshold (`--action-mask`; the paper's Q-net sees no mask).")
    if meta.get("layer_norm"):
        note += " Ablation: the Q-network has LayerNorm before each hidden ReLU (`--layer-norm`; the paper's has none)."
    if meta.get("rms_eps", RMS_EPS) != RMS_EPS:
        note += (f" Variant: RMSProp's epsilon is {meta['rms_eps']:g} (`--rms-eps`), inside the square root, where the "
                 f"presets keep DQN's {RMS_EPS:g}.")
    if meta.get("critic_gate") and not meta.get("noop_targets"):
        note += (" Without the no-op targets (`--no-noop-targets`; the learner before session 35): a gated skill's Q "
                 "is trained only where the replay holds its no-op.")
    if meta.get("noop_targets"):
        note += (" Each sampled state also trains Q of every skill the critic gate stops there on its exact outcome, "
                 "a one-step no-op (`--noop-targets`, the default with the gate since session 35; the Q-net still "
                 "sees no mask).")
    if meta.get("noop_achieved"):
        note += " Skills the critics read as already achieved get the same targets (`--noop-achieved`)."
    if meta.get("noop_augment"):
        note += (f" The same targets also at a copy of each sampled state with each skill value, with probability "
                 f"{meta['noop_augment']:g}, redrawn below its gate (`--noop-augment`)"
                 + (f", and each other, with probability {meta['noop_augment_up']:g}, redrawn in [gate, 1] "
                    "(`--noop-augment-up`)" if meta.get("noop_augment_up") else "") + ".")
    elif meta.get("noop_targets"):
        note += (" No augmented states (its replay holds no Z(s) to redraw)." if not _repr(meta).input_has_z
                 else " No augmented states (`--noop-augment 0`).")
    if meta.get("critic_gate") and not _repr(meta).input_has_z:
        note += (" Its critic gate and no-op targets read the skills' critics apart from the DDQN's input "
                 "(`Trainer.critics`, since session 36), so it runs the same gated skills as the VFS rows.")
    elif meta.get("policies") == "learned" and not meta.get("critic_gate"):
        note += (" Without the critic gate: a learned skill starts wherever its object is present and it has not "
                 "succeeded, even where it cannot succeed (up to tau steps spent).")
    return note


def _row_note(meta) -> str:
    rep, label = _repr(meta), vfs_label(meta)
    if label == "oracle VFS":
        return "This row is the oracle VFS: exact critics, oracle skill policies."
    where = (f"the encoder (`{meta.get('repr_dir')}`) was trained offline by `experiments.train_repr` without the "
             "skills' values" + (", its codes standardized by their mean and std on its training observations "
                                  "(`--standardize-codes`)" if rep.standardize else "") if meta.get("repr_dir") else
             "the encoder is trained with the DDQN (`vfs_jax.repr.online`)")
    if rep.name == "vfs":
        return (f"This row: {label} (learned: from `{meta.get('skills')}`, trained by `experiments.train_skills`; "
                "oracle: exact values / BFS policies).")
    if rep.with_z:
        return f"This row: {label}, Z(s) beside a {rep.dim}-d {rep.base} embedding; {where}."
    return f"This row: {label}; {where}, under the same DDQN and skills as the VFS rows."


def table1_md(meta, rows, paper, cols) -> str:
    ceiling = {}
    for path in CEILINGS:
        if path.exists():
            ceiling.update({r["task"]: r for r in json.loads(path.read_text()).get("rows", [])})
    row = paper_row(meta)
    head, sep, cell = _noop_columns(rows)
    out = [f"# Table 1: success rate (and SPL) of {row} + DDQN\n\n", _header(meta),
           "Success over held-out layouts x seeds with a 95% Wilson interval, evaluation epsilon 0.05 (DQN's "
           "convention) and 0 (greedy); SPL against `envs.maze.bfs.optimal_steps`. "
           + row_note(meta) + "\n\n",
           f"| task | paper {row} | ours, {vfs_label(meta)} (eps 0.05) | ours (eps 0) | SPL ours | SPL paper | "
           "skills/ep | "
           f"scripted ceiling | n |{head}\n|---|---|---|---|---|---|---|---|---|{sep}\n"]
    for task, r in rows.items():
        col = cols[task]
        ps = paper_value(paper, "table1_success", row, col)
        if ps is None:  # the size ablation's rows are in the appendix table
            ps = paper_value(paper, "appendix_embedding_size_success", row, col)
        spl_p = paper_value(paper, "appendix_spl_and_combinations", row, col)
        e, g = r["eps_0.05"], r["eps_0.0"]
        ceil = ceiling.get(task, {}).get("success")
        out.append(f"| {task} | {'' if ps is None else f'{ps:.2f}'} | {_fmt(e)} | {_fmt(g)} | {e['spl']:.2f} | "
                   f"{'' if spl_p is None else f'{spl_p:.2f}'} | {e['mean_skills']:.1f} | "
                   f"{'' if ceil is None else f'{ceil:.2f}'} | {e['n']} |{cell(r)}\n")
    out.append("\nKeyCorridor-* ends on picking up the ball (MiniGrid's task), KeyCorridorGoal-* on reaching the goal "
               "square that replaces it; the paper's KC columns are shown beside both.\n")
    out.append(_stopped(rows))
    out.append(_earlier(meta, rows))
    return "".join(out)


def _stopped(rows) -> str:
    """A line naming the rows whose training the stop rule ended before the preset's last chunk."""
    early = [(t, r) for t, r in rows.items() if r.get("chunks_trained", r.get("chunks", 0)) < r.get("chunks", 0)]
    if not early:
        return ""
    rule = early[0][1].get("stop") or {}
    who = "every seed of one config" if rule.get("scope") == "config" else "every seed"
    return (f"\nStopped early by the preset's rule (`vfs_jax.rl.plateau`: {who} at >= "
            f"{rule.get('success')} on the learning-curve layouts at {rule.get('patience')} evaluations in a row after "
            "epsilon's decay): " + "; ".join(f"{t} after {r['chunks_trained']} of {r['chunks']} chunks"
                                            for t, r in early) + ".\n")


T2_NAMES = {"Raw Observations": "Raw"}  # Table 2's name of a Table 1 row where they differ


def zero_shot(row: dict) -> tuple[dict | None, dict]:
    """(the paper's protocol: only the target's skills, or None where not measured; all 13 skills) of a Table 2
    row. Rows written before the protocol existed (no "skills" key) hold only the all-skills numbers."""
    if row.get("skills") == "target":
        return row, row["all_skills"]
    return None, row


def table2_md(meta, rows, transfer, paper) -> str:
    p2 = paper["table2_zero_shot_from_KC7_success"]
    out = ["# Table 2: zero-shot transfer\n\n", _header(meta)]
    head, sep, cell = _noop_columns(rows)
    if not rows:
        return "".join(out + ["Not run in this invocation (the source task was not trained).\n"])
    allowed = sorted({", ".join(r["allowed"]) for r in rows.values() if "allowed" in r})
    older = [t for t, r in rows.items() if "allowed" not in r]
    which = "; ".join(allowed) or "GoTo(door), GoTo(goal), OpenDoor, UnlockDoor"
    if older and allowed:
        which += f" ({', '.join(older)}: an earlier row, with UnlockDoor as well)"
    out.append(f"Trained on {transfer[0]}, evaluated with no updates on the targets. As in the paper (§5.2: \"we "
               "ignore any invalid actions\"; App. A.1: the key and unlocking skills are not valid in MultiRoom), the "
               "policy picks only among the target's own skills (`vfs_jax.skills.available`: those whose object "
               f"the target's generator places, UnlockDoor only with a key; here {which}); the last columns let it "
               "pick any of the 13.\n\n"
               f"| target | paper {paper_row(meta)} | paper HRL-Target | ours zero-shot (eps 0.05) | ours (eps 0) "
               f"| SPL | ours, all 13 skills (eps 0.05) | (eps 0) | ours HRL-Target |{head}\n"
               f"|---|---|---|---|---|---|---|---|---|{sep}\n")
    cols = {"MultiRoom-N4-S5": "MR4", "MultiRoom-N10-S4": "MR10"}
    for t, r in rows.items():
        c = cols.get(t)
        pval = paper_value(paper, "table2_zero_shot_from_KC7_success", T2_NAMES.get(paper_row(meta), paper_row(meta)),
                           c) if c else None  # Table 2 has no VFS + X or size-ablation rows
        pv = "" if pval is None else f"{pval:.2f}"
        ph = f"{p2['rows']['HRL-Target'][p2['columns'].index(c)]:.2f}" if c else ""
        tgt = _fmt(r["hrl_target"]) if "hrl_target" in r else "not trained here"
        ours, every = zero_shot(r)
        mine = (f"{_fmt(ours['eps_0.05'])} | {_fmt(ours['eps_0.0'])} | {ours['eps_0.05']['spl']:.2f}" if ours
                else "not measured (an earlier run) | | ")
        out.append(f"| {t} | {pv} | {ph} | {mine} | {_fmt(every['eps_0.05'])} | {_fmt(every['eps_0.0'])} | {tgt} |"
                   f"{cell(r)}\n")
    out.append(_per_seed(rows))
    out.append(_earlier(meta, rows))
    return "".join(out)


def _per_seed(rows) -> str:
    """Each seed's zero-shot success and the skill each failed episode ended on (rows since session 27)."""
    lines = []
    for t, r in rows.items():
        ours, _ = zero_shot(r)
        for eps in ("0.05", "0.0"):
            cell = (ours or {}).get(f"eps_{eps}", {})
            if "per_seed" in cell:
                ends = ", ".join(f"{k} {v}" for k, v in sorted(cell.get("failed_last_skill", {}).items())) or "none"
                lines.append(f"- {t}, eps {eps}: per seed {' / '.join(f'{x:.2f}' for x in cell['per_seed'])}; "
                             f"failed episodes ended on: {ends}\n")
    return ("\nPer seed (the target's skills):\n" + "".join(lines) + "\n") if lines else ""


def learning_curves(results: pathlib.Path, curves: dict, preset) -> None:
    """One PNG per task: evaluation success against high-level steps per run, mean +- std over seeds."""
    try:
        import matplotlib
    except ImportError:  # the GPU image may lack it; the curves are in curves.json either way
        print("matplotlib is not installed: no learning-curve PNGs (the data is in curves.json)")
        return
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for task, hist in curves.items():
        pts = [(h["transitions_per_run"], np.asarray(h["eval_success"])) for h in hist if "eval_success" in h]
        if not pts:
            continue
        x = np.array([p[0] for p in pts])
        ys = np.stack([p[1] for p in pts])  # [points, runs]
        fig, ax = plt.subplots(figsize=(7, 3.2))
        n_cfg = len(preset.sweep)
        for i in range(n_cfg):
            y = ys[:, i * preset.seeds:(i + 1) * preset.seeds]
            m, s = y.mean(1), y.std(1)
            c = preset.sweep[i]
            label = f"lr {c['lr']:g}, gamma {c['gamma']:g}, target {c['target_period']}" if n_cfg > 1 else "mean"
            ax.plot(x, m, marker="o", ms=3, label=label)
            ax.fill_between(x, np.clip(m - s, 0, 1), np.clip(m + s, 0, 1), alpha=0.15)
        ax.set_xlabel("high-level steps per run")
        ax.set_ylabel("success (eps 0.05)")
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(f"{task} ({preset.name}{', reduced' if preset.name != 'full' else ''}; mean +- std over "
                     f"{preset.seeds} seeds)", fontsize=8)
        ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        fig.tight_layout()
        fig.savefig(results / f"curve_{task}.png", dpi=110)
        plt.close(fig)


def _tables_of(folder: pathlib.Path) -> pathlib.Path:
    """The folder holding a call's tables: `folder`, or its `partial/` where the call was cut off after a task."""
    for f in (folder, folder / "partial"):
        if (f / "table1.json").exists():
            return f
    raise SystemExit(f"--merge: no table1.json in {folder} nor in {folder / 'partial'}")


def merge(src: pathlib.Path, dst: pathlib.Path, replace_other: bool = False) -> tuple[str, ...]:
    """Add the rows of another call's tables (`src`, e.g. a device call's results brought back) to `dst`'s, as
    if that call had written into `dst` (`merged_rows`, `write_outputs`): its rows replace `dst`'s rows of the
    same tasks, the others stay with their own commit and device, and Table 2 is `src`'s where it trained the
    source. Tables of another kind of run (`MERGE_KEYS`) are refused, or with `replace_other` set aside into
    `dst/replaced/` as train_maze does (never deleted). Returns the tasks added."""
    from experiments.train_maze import PRESETS

    src = _tables_of(src)
    t1 = json.loads((src / "table1.json").read_text())
    meta = {k: v for k, v in t1.items() if k not in ("rows", "paper", "paper_spl")}
    if diff := other_kind(dst, meta):
        said = ", ".join(f"{k}: {a!r} in {dst}, {b!r} in {src}" for k, (a, b) in diff.items())
        if not replace_other:
            raise SystemExit(f"--merge: {src} holds another kind of run than {dst} ({said}); nothing merged "
                             "(--replace-other sets the folder's tables aside first)")
        print(f"{dst} held the tables of another kind of run ({said}); moved them to {set_aside(dst)}",
              file=sys.stderr)
    read = lambda name, key: json.loads((src / name).read_text()).get(key, {}) if (src / name).exists() else {}
    tasks = tuple(t1["rows"])
    table2 = read("table2.json", "rows") if meta.get("transfer_source") in tasks else {}
    rows1, rows2, sweeps, curves = merged_rows(dst, meta, tasks, t1["rows"], table2, read("sweep.json", "sweeps"),
                                               read("curves.json", "curves"))
    write_outputs(dst, {**meta, "partial": False}, PRESETS[meta["preset"]], rows1, rows2, sweeps, curves)
    return tasks


def main(argv=None):
    """Re-render the markdown tables and the curves from a results folder's JSON files (no training), or first
    merge another call's tables into it (`--merge SRC`)."""
    import argparse

    from experiments.train_maze import PAPER, PAPER_COL, PRESETS

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("results", nargs="?", default=str(ROOT / "results" / "maze"))
    ap.add_argument("--merge", metavar="SRC", default=None,
                    help="a results folder of another call of the same kind (e.g. a device call's): its rows "
                         "join the tables in RESULTS (its partial/ when the call was cut off)")
    ap.add_argument("--replace-other", action="store_true",
                    help="with --merge: tables of another kind of run in RESULTS move to RESULTS/replaced/ first "
                         "(default: refused)")
    a = ap.parse_args(argv)
    res = pathlib.Path(a.results)
    if a.replace_other and not a.merge:
        raise SystemExit("--replace-other applies to --merge only")
    if a.merge:
        tasks = merge(pathlib.Path(a.merge), res, a.replace_other)
        print(f"merged {', '.join(tasks)} from {a.merge} into {res}", file=sys.stderr)
        return
    t1 = json.loads((res / "table1.json").read_text())
    t2 = json.loads((res / "table2.json").read_text())
    preset = PRESETS[t1["preset"]]
    meta = {k: v for k, v in t1.items() if k not in ("rows", "paper", "paper_spl")}
    (res / "table1.md").write_text(table1_md(meta, t1["rows"], PAPER, PAPER_COL))
    (res / "table2.md").write_text(table2_md({**meta, **{k: t2[k] for k in ("wall_s",) if k in t2}}, t2["rows"],
                                             preset.transfer, PAPER))
    learning_curves(res, json.loads((res / "curves.json").read_text())["curves"], preset)


# The DDQN's no-op target variants (`DDQNConfig` fields of the same names) and their values before they existed:
# each run's meta records them, and tables written before one existed hold that value
NOOP_VARIANTS = {"noop_targets": False, "noop_achieved": False, "noop_augment": 0.0, "noop_augment_up": 0.0}
# train_maze's default with the critic gate since session 35: the no-op targets at states augmented with
# probability 0.3 (results/maze/s34_noop_aug0.3: zero-shot MR4 0.91 against 0.75, every Table 1 row 0.99-1.00)
NOOP_DEFAULT = {"noop_targets": True, "noop_augment": 0.3}


def noop_defaults(critic_gate: bool, input_has_z: bool = True) -> dict:
    """The no-op target fields train_maze uses unless told otherwise: `NOOP_DEFAULT` with the gate, else none;
    not augmented where the replay holds no Z(s) to redraw (a baseline, `maze_reprs.Repr.input_has_z`)."""
    out = {**NOOP_VARIANTS, **(NOOP_DEFAULT if critic_gate else {})}
    return out if input_has_z else {**out, "noop_augment": 0.0}


def noop_changes(critic_gate: bool, fields: dict, input_has_z: bool = True) -> dict:
    """The no-op target fields of `fields` (absent or None: their `NOOP_VARIANTS` value) that differ from
    `noop_defaults(critic_gate, input_has_z)`: only `noop_targets` when that differs, else the others that do (the
    results folder's suffixes and the summary's labels both read this)."""
    m = {**NOOP_VARIANTS, **{k: fields[k] for k in NOOP_VARIANTS if fields.get(k) is not None}}
    d = noop_defaults(critic_gate, input_has_z)
    if m["noop_targets"] != d["noop_targets"]:
        return {"noop_targets": m["noop_targets"]}
    return {k: m[k] for k in ("noop_achieved", "noop_augment", "noop_augment_up") if m[k] != d[k]}


def noop_label(meta) -> str:
    """What a row's no-op target fields change from `noop_defaults` (for the summary's labels; "" when none)."""
    ch = noop_changes(bool(meta.get("critic_gate")), meta, _repr(meta).input_has_z)
    if "noop_targets" in ch:
        return ", without no-op targets" if not ch["noop_targets"] else ", variant: no-op targets"
    parts = ([f"augmented {ch['noop_augment']:g}" if ch["noop_augment"] else "not augmented"]
             if "noop_augment" in ch else []) + (["+ achieved"] if "noop_achieved" in ch else []) + (
        [f"/ {ch['noop_augment_up']:g} up"] if "noop_augment_up" in ch else [])
    return ", variant: no-op targets " + " ".join(parts) if parts else ""


# "skills_fingerprint": the same skills folder retrained holds other skills (tables before the key: None)
MERGE_KEYS = ("preset", "repr", "repr_dim", "repr_standardize", "critics", "policies", "critic_gate", "action_mask",
              "layer_norm", "rms_eps", *NOOP_VARIANTS, "skills", "skills_fingerprint", "seeds")


def _kind(table: dict, key: str, default: dict):
    v = table.get(key, default.get(key))
    if key == "skills" and v is not None:  # the same folder however it was spelled (relative, absolute)
        v = str(pathlib.Path(v).resolve())
    return v


def other_kind(results: pathlib.Path, meta: dict) -> dict:
    """{key: (the table's, this run's)} for the `MERGE_KEYS` where the tables in `results` come from another
    kind of run than `meta` ({} when they are the same kind, or there are none)."""
    f = results / "table1.json"
    if not f.exists():
        return {}
    old = json.loads(f.read_text())
    # tables written before a key existed hold its default; before "seeds" existed, a row's episode count
    # (layouts x seeds) tells them
    default = {"repr": "vfs", "repr_dim": 13, "repr_standardize": False, "critic_gate": False, "action_mask": False,
               "layer_norm": False, "rms_eps": RMS_EPS, **NOOP_VARIANTS,
               "skills_fingerprint": None}
    if "seeds" not in old and meta.get("layouts"):
        n = next((r["eps_0.05"]["n"] for r in old.get("rows", {}).values()), None)
        default["seeds"] = None if n is None else n // meta["layouts"]
    pairs = {k: (_kind(old, k, default), _kind(meta, k, default)) for k in MERGE_KEYS}
    fp = pairs["skills_fingerprint"]
    if fp[0] is not None and fp[0] == fp[1]:  # the same skills read from another path (a device call's checkout)
        pairs.pop("skills")
    return {k: v for k, v in pairs.items() if v[0] != v[1]}


def set_aside(results: pathlib.Path) -> pathlib.Path:
    """Move the finished tables of `results` (another kind of run's) into `results/replaced/<commit>-<i>/`,
    so a run of a new kind never deletes them."""
    old = json.loads((results / "table1.json").read_text())
    i = 0
    while (dest := results / "replaced" / f"{old.get('commit', 'unknown')}-{i}").exists():
        i += 1
    dest.mkdir(parents=True)
    for f in results.iterdir():
        if f.is_file():
            f.rename(dest / f.name)
    return dest


def earlier_rows(results: pathlib.Path, meta: dict, tasks) -> tuple[dict, dict, dict, dict]:
    """(table1, table2, sweeps, curves) rows that `results` already holds for tasks this call does not
    train, when they come from the same kind of run (`MERGE_KEYS`): a call on a few tasks then adds its
    rows to the table instead of replacing it. Each row keeps its own commit, date and command ("run").
    Tables of another kind are not merged; `write_outputs` sets them aside before writing."""
    f = results / "table1.json"
    if not f.exists() or other_kind(results, meta):
        return {}, {}, {}, {}
    old = json.loads(f.read_text())
    keep = lambda rows: {t: r for t, r in rows.items() if t not in tasks}
    run = {**{k: old.get(k) for k in ("commit", "date", "command")}, "explore_noop": old.get("explore_noop", False),
           "device": runinfo.device_label(old) if old.get("backend") else None}
    t1 = {t: {"run": run, **r} for t, r in keep(old.get("rows", {})).items()}
    t2_file = results / "table2.json"
    t2 = json.loads(t2_file.read_text()).get("rows", {}) if t2_file.exists() else {}
    src = meta.get("transfer_source")
    t2 = {} if src in tasks else {t: {"run": run, **r} for t, r in t2.items()}
    sweeps = keep(json.loads((results / "sweep.json").read_text()).get("sweeps", {})) if (
        results / "sweep.json").exists() else {}
    curves = keep(json.loads((results / "curves.json").read_text()).get("curves", {})) if (
        results / "curves.json").exists() else {}
    return t1, t2, sweeps, curves


def merged_rows(results: pathlib.Path, meta: dict, tasks, table1, table2, sweeps, curves):
    """This call's rows over the folder's other rows of the same kind as they are now (read again at each write,
    so rows another call wrote meanwhile for other tasks are kept); Table 2 is this call's when it trained the
    source, else the folder's. Each Table 2 row gains its target's own policy (HRL-Target) where Table 1 has it."""
    old1, old2, old_sweeps, old_curves = earlier_rows(results, meta, tasks)
    t1, t2 = {**old1, **table1}, dict(table2 or old2)
    for t in t2:
        if t in t1:
            t2[t] = {**t2[t], "hrl_target": t1[t]["eps_0.05"]}
    return t1, t2, {**old_sweeps, **sweeps}, {**old_curves, **curves}


def write_outputs(results, meta, preset, table1, table2, sweep_log, curves):
    from experiments.train_maze import PAPER, PAPER_COL

    results.mkdir(parents=True, exist_ok=True)
    if not meta.get("partial") and (diff := other_kind(results, meta)):
        dest = set_aside(results)
        said = ", ".join(f"{k}: {a!r} there, {b!r} here" for k, (a, b) in diff.items())
        print(f"{results} held the tables of another kind of run ({said}); moved them to {dest}", file=sys.stderr)
    write_json(results / "table1.json", {**meta, "rows": table1, "paper": PAPER["table1_success"],
                                         "paper_spl": PAPER["appendix_spl_and_combinations"]})
    write_json(results / "table2.json", {**meta, "source": preset.transfer[0] if preset.transfer else None,
                                         "rows": table2, "paper": PAPER["table2_zero_shot_from_KC7_success"]})
    write_json(results / "sweep.json", {**meta, "sweeps": sweep_log})
    write_json(results / "curves.json", {**meta, "curves": curves})
    (results / "table1.md").write_text(table1_md(meta, table1, PAPER, PAPER_COL))
    (results / "table2.md").write_text(table2_md(meta, table2, preset.transfer, PAPER))
    learning_curves(results, curves, preset)


if __name__ == "__main__":
    main()
