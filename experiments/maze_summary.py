"""One page of every maze row we have beside the paper's (issue 17): Table 1 success, the appendix's SPL
table (with the VFS + X combinations), Table 2 zero-shot and the embedding-size ablation.

    python -m experiments.maze_summary [RESULTS]   # default results/maze -> RESULTS/summary.md

Reads the `table1.json` / `table2.json` / `sweep.json` that `train_maze` wrote in RESULTS, its direct
sub-folders (a folder's `partial/` tables where its run has not finished) and the tables a newer run replaced
(`<folder>/replaced/*`), one row per label (representation, size, critics, policies, ablation or variant);
where two folders hold the same row and task, the newest (by date, then RESULTS itself, then by name) is shown.
The paper's KC3 / KC7 columns take our goal-square KeyCorridor where a row has it (the baselines train there),
else MiniGrid's KeyCorridor. Each cell is ours with the paper's number in brackets; an empty cell was not run.
"""

import argparse
import json
import pathlib

from experiments import runinfo
from experiments.maze_reprs import Repr
from experiments.maze_tables import NOOP_EVAL, RMS_EPS, T2_NAMES, baseline_skills, noop_label, zero_shot

ROOT = pathlib.Path(__file__).resolve().parents[1]
COLS = {"MR2": ("MultiRoom-N2-S4",), "MR4": ("MultiRoom-N4-S5",), "MR6": ("MultiRoom-N6",),
        "MR10": ("MultiRoom-N10-S4",), "KC3": ("KeyCorridorGoal-S3R3", "KeyCorridor-S3R3"),
        "KC7": ("KeyCorridorGoal-S6R3", "KeyCorridor-S6R3")}
EPS = "eps_0.05"  # the tables' evaluation: epsilon 0.05
# (title, which table file, the paper's table, metric, our column)
TABLES = (("Table 1: success rate", "table1", "table1_success", "success", EPS),
          ("Appendix: SPL, with the VFS + X combinations", "table1", "appendix_spl_and_combinations", "spl", EPS),
          ("Table 2: zero-shot success, trained on KC7 (KeyCorridorGoal-S6R3)", "table2",
           "table2_zero_shot_from_KC7_success", "success", EPS),
          ("Appendix: embedding size (success)", "table1", "appendix_embedding_size_success", "success", EPS),
          ("Table 1, greedy with a random skill after a no-op (the rule every row trains with)", "table1",
           "table1_success", "success", NOOP_EVAL),
          ("Table 2, greedy with a random skill after a no-op", "table2", "table2_zero_shot_from_KC7_success",
           "success", NOOP_EVAL))


def _label(meta) -> tuple[str, str]:
    """(our row's label, the paper's row name) of a results file's meta."""
    rep = Repr.of(meta)
    c, p = meta.get("critics", "oracle"), meta.get("policies", "oracle")
    gate = bool(meta.get("critic_gate"))
    skills = "oracle" if (c, p) == ("oracle", "oracle") else f"{c} critics, {p} policies"
    if not rep.with_z:  # its critics are the skills' gate alone
        skills = baseline_skills(meta)
    ungated = ", without the critic gate" if p == "learned" and not gate else ""
    mask = (rep.codes_label + ungated + (", ablation: action mask" if meta.get("action_mask") else "")
            + (", ablation: LayerNorm in Q" if meta.get("layer_norm") else "")
            + (f", variant: RMSProp eps {meta['rms_eps']:g}" if meta.get("rms_eps", RMS_EPS) != RMS_EPS else "")
            + noop_label(meta))
    return f"{rep.paper_row()} ({skills}{mask})", rep.paper_row()


def collect(results: pathlib.Path) -> dict:
    """{label: {"paper": name, "table1": {task: row}, "table2": {task: row}, "sources": [paths]}}."""
    rows = {}
    subs = sorted(d for d in results.iterdir() if d.is_dir() and d.name != "partial")
    subs += [r for d in subs if (d / "replaced").is_dir() for r in sorted((d / "replaced").iterdir()) if r.is_dir()]
    found = [(f, json.loads(f.read_text())) for d in [results, *subs] for f in
             [d / "table1.json" if (d / "table1.json").exists() else d / "partial" / "table1.json"] if f.exists()]
    found.sort(key=lambda ft: ft[1].get("date", ""), reverse=True)  # a label's newest tables first (stable: by name)
    for f, t1 in found:
        label, paper = _label(t1)
        r = rows.setdefault(label, {"paper": paper, "table1": {}, "table2": {}, "sweeps": {}, "sources": []})
        t2 = json.loads((f.parent / "table2.json").read_text()) if (f.parent / "table2.json").exists() else {}
        sw = json.loads((f.parent / "sweep.json").read_text()) if (f.parent / "sweep.json").exists() else {}
        new1 = {t: v for t, v in t1.get("rows", {}).items() if t not in r["table1"]}
        new2 = {t: v for t, v in t2.get("rows", {}).items() if t not in r["table2"]}
        if not (new1 or new2):
            continue  # every task of it is shown from newer tables
        r["sources"].append(str(f.parent.relative_to(ROOT) if f.is_relative_to(ROOT) else f.parent))
        r["table1"].update(new1)
        r["table2"].update(new2)
        for t, v in sw.get("sweeps", {}).items():
            r["sweeps"].setdefault(t, v)
    return rows


def _cell(ours: dict, tasks, metric: str, paper, kind: str = "table1", col: str = EPS) -> str:
    hit = next((ours[t] for t in tasks if t in ours), None)
    mark = ""
    if hit is not None and kind == "table2":  # the paper's protocol where measured, else all 13 skills (+)
        target, every = zero_shot(hit)
        hit, mark = (target, "") if target else (every, "+")
    mine = "" if hit is None or col not in hit else f"{hit[col][metric]:.2f}{mark}"
    ref = "" if paper is None else f"({paper:.2f})"
    return f"{mine} {ref}".strip()


def summary_md(rows: dict, paper_tables: dict) -> str:
    rows = dict(sorted(rows.items(), key=lambda kv: (kv[1]["paper"] != "VFS", kv[0])))  # VFS rows first, then A-Z
    out = ["# Maze: every row we have beside the paper's\n\n",
           "Ours (evaluation epsilon 0.05) with the paper's number in brackets; an empty cell was not run. "
           "Every row is a REDUCED run (cpu preset unless its table says otherwise); its table1.md under the "
           "source folder gives the command, commit, seeds and intervals. Written by "
           "`python -m experiments.maze_summary`.\n"]
    for title, kind, key, metric, col in TABLES:
        t = paper_tables[key]
        cols = t["columns"]
        body = []
        for label, r in rows.items():
            name = T2_NAMES.get(r["paper"], r["paper"]) if kind == "table2" else r["paper"]
            if name not in t["rows"]:
                continue
            prow = t["rows"][name]
            cells = [_cell(r[kind], COLS[c], metric, prow[i], kind, col) for i, c in enumerate(cols)]
            if any(c and not c.startswith("(") for c in cells):
                body.append(f"| {label} | " + " | ".join(cells) + " |\n")
        out += [f"\n## {title}\n\n| row | " + " | ".join(cols) + " |\n" + "|---" * (len(cols) + 1) + "|\n", *body]
        if not body:
            out.append("| (no rows run yet) |" + " |" * len(cols) + "\n")
        if col == NOOP_EVAL:
            out.append("\nEpsilon 0 with the skill after a one-step no-op drawn at random (`DDQNConfig.explore_noop`, "
                       "on in every preset's training): a greedy policy that picks a no-op no longer repeats it to the "
                       "end of the episode. The paper reports no such column; its number is in brackets for scale.\n")
        elif kind == "table2":
            out.append("\nThe policy picks only among the target's own skills, as in the paper (\"we ignore any "
                       "invalid actions\"); + marks a row measured before that protocol, with all 13 skills "
                       "selectable.\n")
    out.append("\n## Sweeps\n\nEvery row gets the same vmapped sweep (its preset's configs); the validation success of "
               "each config (validation layouts, never the test ones) and the one reported (*).\n\n"
               "| row | task | configs (lr, gamma, eps decay, target period): validation success |\n|---|---|---|\n")
    for label, r in rows.items():
        for t, sw in r["sweeps"].items():
            vals = sw.get("validation_success") or [None] * len(sw["configs"])
            cells = [f"({c['lr']:g}, {c['gamma']:g}, {c['eps_decay_iters']}, {c['target_period']}): "
                     + ("-" if v is None else f"{v:.2f}") + ("*" if i == sw.get("chosen") else "")
                     for i, (c, v) in enumerate(zip(sw["configs"], vals, strict=True))]
            out.append(f"| {label} | {t} | {'; '.join(cells)} |\n")
    out.append("\n## Sources\n\n" + "".join(f"- {label}: {', '.join(f'`{s}`' for s in r['sources'])}\n"
                                           for label, r in rows.items()))
    return "".join(out)


def main(argv=None) -> pathlib.Path:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("results", nargs="?", default=str(ROOT / "results" / "maze"))
    a = ap.parse_args(argv)
    res = pathlib.Path(a.results)
    out = res / "summary.md"
    out.write_text(summary_md(collect(res), runinfo.paper_tables()))
    return out


if __name__ == "__main__":
    print(main())
