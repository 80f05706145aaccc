"""The README's `padlevels`, `contact`, `hold` and `thumb` tables: what the pads read while the plug slides at
the speed each pusher pushes, and per evaluation how often the hand came down on the plug and how deep it
pushed; `hold` and `thumb` are the same for the runs whose expert held the seated plug still before letting
go (tried at 5ee3170, reverted) and turned its thumb over 12 steps (tried at 742c6e5, reverted).

    python results/pad-levels/table.py      # reads the reports named below, writes padlevels.readme.json
                                            # and contact.readme.json here
    python benchmarks/readme_tables.py padlevels results/pad-levels/padlevels.readme.json
    python benchmarks/readme_tables.py contact results/pad-levels/contact.readme.json
    python benchmarks/readme_tables.py hold results/pad-levels/hold.readme.json
    python benchmarks/readme_tables.py thumb results/pad-levels/thumb.readme.json
    python benchmarks/readme_tables.py slam results/pad-levels/slam.readme.json

`slam`: runs/dry's policies evaluated again once a plug driven onto its seat too fast breaks (eca17b1), with
ACT beside them, and the runs whose expert held the seated plug for 6 steps (tried at e92bcbb, reverted).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from deco.eval.report import paired_outcomes, wilson_interval  # noqa: E402
from pad_levels import fmt_percentiles  # noqa: E402
from touch_tracking import bootstrap_slope, slope  # noqa: E402

DEEP = 0.0186  # m: the deepest third of the seat range (18.6-25.8 mm on these seeds), as the tracking table
# benchmarks/pad_levels.py --json outputs in levels/, in the table's order, with the label of a policy's row
LEVELS = [
    ("expert.json", None),
    ("DECO.json", "DECO's own push, 40 demos"),
    ("DECO.p.json", "DECO.p's own push, 40 demos"),
    ("d120_DECO.p.json", "DECO.p's own push, 120 demos"),
]


def cell(folder: str, policy: str) -> str:
    """A learning-benchmark evaluation cell's report, relative to this folder."""
    return f"{folder}/{policy}/plug_insert/eval_info.json"


# (row label, execution, report, the report it is paired with or None), relative to this folder
REPORTS = [
    ("touch expert", "scripted", "experts/expert/eval_info.json", None),
    ("blind expert", "scripted", "experts/blind/eval_info.json", None),
    ("DECO", "4 actions per chunk", cell("cw4t/evals", "DECO"), None),
    ("DECO.p", "4 actions per chunk", cell("cw4t/evals", "DECO.p"), cell("cw4t/evals", "DECO")),
    ("DECO.p, touch hidden", "4 actions per chunk", cell("cw4t/evals", "DECO.p-touch-hidden"), cell("cw4t/evals", "DECO.p")),
    ("DECO.ds", "4 actions per chunk", cell("cw4t/evals", "DECO.ds"), cell("cw4t/evals", "DECO")),
    ("DECO.ds, touch hidden", "4 actions per chunk", cell("cw4t/evals", "DECO.ds-touch-hidden"), cell("cw4t/evals", "DECO.ds")),
    ("DECO.p, taxels x 0.45", "4 actions per chunk", "scaled/DECO.p/eval_info.json", cell("cw4t/evals", "DECO.p")),
    ("DECO", "temporal ensemble", "ensemble/DECO/eval_info.json", cell("cw4t/evals", "DECO")),
    ("DECO.p", "temporal ensemble", "ensemble/DECO.p/eval_info.json", "ensemble/DECO/eval_info.json"),
]  # fmt: skip


def replicate_rows(
    folder: str, suffix: str = "", names: tuple[str, ...] = ("DECO.p", "DECO.p@1", "DECO.p@2")
) -> list[tuple]:
    """DECO, then each adapter in `names` beside its touch-hidden evaluation, of one run's folder."""
    rows = [(f"DECO{suffix}", "4 actions per chunk", cell(folder, "DECO"), None)]
    for name in names:
        rows.append((f"{name}{suffix}", "4 actions per chunk", cell(folder, name), cell(folder, "DECO")))
        rows.append(
            (
                f"{name}{suffix}, touch hidden",
                "4 actions per chunk",
                cell(folder, f"{name}-touch-hidden"),
                cell(folder, name),
            )
        )
    return rows


def dp_rows(folder: str) -> list[tuple]:
    """DP against DECO, DP.t against DP, and DP.t with touch hidden, of one run's folder."""
    return [
        ("DP", "4 actions per chunk", cell(folder, "DP"), cell(folder, "DECO")),
        ("DP.t", "4 actions per chunk", cell(folder, "DP.t"), cell(folder, "DP")),
        (
            "DP.t, touch hidden",
            "4 actions per chunk",
            cell(folder, "DP.t-touch-hidden"),
            cell(folder, "DP.t"),
        ),
    ]


HOLD_REPORTS = [
    ("touch expert, holding", "scripted", "hold/experts/expert/eval_info.json", None),
    ("blind expert, holding", "scripted", "hold/experts/blind/eval_info.json", None),
    *replicate_rows("hold/evals", names=("DECO.p",)),
]  # fmt: skip
THUMB_REPORTS = [
    ("touch expert, slow thumb", "scripted", "thumb/experts/expert/eval_info.json", None),
    ("blind expert, slow thumb", "scripted", "thumb/experts/blind/eval_info.json", None),
    *replicate_rows("thumb/evals"),
]  # fmt: skip
TAKEOVER_REPORTS = [
    ("touch expert", "scripted", "takeover/experts/expert/eval_info.json", None),
    ("blind expert", "scripted", "takeover/experts/blind/eval_info.json", None),
    ("DECO, demos", "4 actions per chunk", cell("takeover/plain/evals", "DECO"), None),
    ("DECO.p, demos", "4 actions per chunk", cell("takeover/plain/evals", "DECO.p"), cell("takeover/plain/evals", "DECO")),
    ("DECO.p, demos, touch hidden", "4 actions per chunk", cell("takeover/plain/evals", "DECO.p-touch-hidden"), cell("takeover/plain/evals", "DECO.p")),
    *replicate_rows("takeover/takeovers/evals", ", demos + takeovers"),
]  # fmt: skip
BASELINE_REPORTS = [
    ("DECO", "4 actions per chunk", cell("takeover/plain/evals", "DECO"), None),
    ("DECO.p", "4 actions per chunk", cell("takeover/plain/evals", "DECO.p"), cell("takeover/plain/evals", "DECO")),
    ("DP, the old break rule", "4 actions per chunk", cell("takeover/oldrule/cw4b/evals", "DP"), None),
    *dp_rows("takeover/plain/evals"),
    ("ACT", "4 actions per chunk", cell("takeover/plain/evals", "ACT"), cell("takeover/plain/evals", "DECO")),
    ("DECO.ds", "4 actions per chunk", cell("takeover/plain/evals", "DECO.ds"), cell("takeover/plain/evals", "DECO")),
    ("DECO.ds, touch hidden", "4 actions per chunk", cell("takeover/plain/evals", "DECO.ds-touch-hidden"), cell("takeover/plain/evals", "DECO.ds")),
]  # fmt: skip
DRY_REPORTS = [
    ("touch expert, dry friction", "scripted", "dry/experts/expert/eval_info.json", None),
    ("blind expert, dry friction, slow push only", "scripted", "dry/experts/blind/eval_info.json", None),
    ("blind expert, dry friction, with the hammer blow", "scripted", "dry/experts/blind-blow/eval_info.json", None),
    *replicate_rows("dry/plain/evals"),
    ("DECO.p, value-resolving taxel tokens", "4 actions per chunk", cell("dry/fine/evals", "DECO.p"), cell("dry/plain/evals", "DECO")),
    ("DECO.p, value-resolving taxel tokens, touch hidden", "4 actions per chunk", cell("dry/fine/evals", "DECO.p-touch-hidden"), cell("dry/fine/evals", "DECO.p")),
    *dp_rows("dry/plain/evals"),
]  # fmt: skip
SLAM_REPORTS = [
    ("touch expert, slam rule", "scripted", "slam/experts/expert/eval_info.json", None),
    ("blind expert, slam rule, 4 push speeds or a blow", "scripted", "slam/experts/blind/eval_info.json", None),
    *replicate_rows("slam/plain/evals", ", slam rule"),
    *dp_rows("slam/plain/evals"),
    ("ACT", "4 actions per chunk", cell("slam/plain/evals", "ACT"), cell("slam/plain/evals", "DECO")),
    ("DECO.p, 8000 steps", "4 actions per chunk", cell("slam/long8k/evals", "DECO.p"), cell("slam/plain/evals", "DECO")),
    ("DECO.p, 8000 steps, touch hidden", "4 actions per chunk", cell("slam/long8k/evals", "DECO.p-touch-hidden"), cell("slam/long8k/evals", "DECO.p")),
]  # fmt: skip
SEATHOLD_REPORTS = [
    ("touch expert, seat hold", "scripted", "slam/hold/experts/expert/eval_info.json", None),
    *replicate_rows("slam/hold/evals", ", seat hold"),
]  # fmt: skip
NOISE_REPORTS = [
    ("touch expert", "scripted", "noise/experts/expert/eval_info.json", None),
    ("blind expert", "scripted", "noise/experts/blind/eval_info.json", None),
    *replicate_rows("noise/plain/evals", ", plain demos"),
    *replicate_rows("noise/noisy/evals", ", noisy demos"),
]  # fmt: skip


def episodes(path: str) -> list[dict]:
    return json.loads((HERE / path).read_text())["episodes"]


def contact_row(label: str, execution: str, path: str, paired_with: str | None) -> dict:
    eps = episodes(path)
    n, ok = len(eps), sum(e["success"] for e in eps)
    lo, hi = wilson_interval(ok, n)
    seat = np.array([e["drawn"]["seat_depth"] for e in eps])
    travel = np.array([e["measures"]["deepest_travel"] for e in eps])
    downs = np.array([e["measures"]["touchdowns"] for e in eps])
    pressed = np.array([e["measures"]["pressed_steps"] for e in eps])
    deep = seat > DEEP
    s_lo, s_hi = bootstrap_slope(seat, travel)
    row = {
        "policy": label,
        "execution": execution,
        "success": f"{ok}/{n}",
        "Wilson 95%": f"[{100 * lo:.0f}%, {100 * hi:.0f}%]",
        "seated": f"{sum(e['stages_reached'][1] for e in eps)}/{n}",
        "slope of push on seat [95%]": f"{slope(seat, travel):.2f} [{s_lo:.2f}, {s_hi:.2f}]",
        "touch-downs, median (deep seats)": f"{np.median(downs):.0f} ({np.median(downs[deep]):.0f})",
        "steps pressing, median": f"{np.median(pressed):.0f}",
        "paired": "",
    }
    if paired_with:
        other = {e["seed"]: e["success"] for e in episodes(paired_with)}
        p = paired_outcomes({e["seed"]: e["success"] for e in eps}, other)
        every = (
            REPORTS
            + HOLD_REPORTS
            + THUMB_REPORTS
            + NOISE_REPORTS
            + TAKEOVER_REPORTS
            + BASELINE_REPORTS
            + DRY_REPORTS
            + SLAM_REPORTS
            + SEATHOLD_REPORTS
        )
        base = next(r[0] + ", " + r[1] for r in every if r[2] == paired_with)
        row["paired"] = f"against {base}: {p['only_a']} / {p['only_b']}, p = {p['p_mcnemar']:.2g}"
    return row


def q(values: list[float] | None, unit: str) -> str:
    return fmt_percentiles(values, unit, missing="")


def level_rows() -> list[dict]:
    rows = []
    for name, label in LEVELS:
        run = json.loads((HERE / "levels" / name).read_text())
        for r in run["results"]:
            pusher = r["pusher"]
            if label is not None:
                if pusher.startswith("touch expert"):
                    continue  # the expert's rows are expert.json's (the same seeds, the same figures)
                pusher = label
            rows.append(
                {
                    "pusher": pusher,
                    "success": f"{r['successes']}/{r['episodes']}",
                    "sliding: steps": r["sliding_steps"],
                    "sliding: pads p10 / p50 / p90": q(r["sliding_pads_n"], "N"),
                    "sliding: travel p10 / p50 / p90": q(r["sliding_travel_mm"], "mm/step"),
                    "on the seat: steps": r["seated_steps"],
                    "on the seat: pads p10 / p50 / p90": q(r["seated_pads_n"], "N"),
                    "let go (of them, unseated)": f"{r['releases']} ({r['releases_unseated']})"
                    if "releases" in r
                    else "",
                }
            )
    return rows


def write(
    name: str, rows: list[dict], commit: str, command: str, note: str, n_left: int, machine: str = ""
) -> None:
    table = {
        "commit": commit,
        "date": "2026-12-24",
        "machine": machine or MACHINE,
        "command": command,
        "note": note,
        "columns": list(rows[0]),
        "align": ["left"] * n_left + ["right"] * (len(rows[0]) - n_left),
        "rows": rows,
    }
    (HERE / f"{name}.readme.json").write_text(json.dumps(table, indent=1) + "\n")


def main() -> None:
    write("padlevels", level_rows(), LEVELS_COMMIT, LEVELS_COMMAND, LEVELS_NOTE, 1)
    write("contact", [contact_row(*r) for r in REPORTS], CONTACT_COMMIT, CONTACT_COMMAND, CONTACT_NOTE, 2)
    write("hold", [contact_row(*r) for r in HOLD_REPORTS], HOLD_COMMIT, HOLD_COMMAND, HOLD_NOTE, 2)
    write("thumb", [contact_row(*r) for r in THUMB_REPORTS], THUMB_COMMIT, THUMB_COMMAND, THUMB_NOTE, 2, ZEN5)
    write("noise", [contact_row(*r) for r in NOISE_REPORTS], NOISE_COMMIT, NOISE_COMMAND, NOISE_NOTE, 2, ZEN5)
    rows = [contact_row(*r) for r in TAKEOVER_REPORTS]
    write("takeover", rows, TAKEOVER_COMMIT, TAKEOVER_COMMAND, TAKEOVER_NOTE, 2, ZEN5)
    rows = [contact_row(*r) for r in BASELINE_REPORTS]
    write("baselines", rows, TAKEOVER_COMMIT, BASELINE_COMMAND, BASELINE_NOTE, 2, ZEN5)
    write("dry", [contact_row(*r) for r in DRY_REPORTS], DRY_COMMIT, DRY_COMMAND, DRY_NOTE, 2, ZEN5)
    rows = [contact_row(*r) for r in SLAM_REPORTS + SEATHOLD_REPORTS]
    write("slam", rows, SLAM_COMMIT, SLAM_COMMAND, SLAM_NOTE, 2, SLAM_MACHINE)


CONTACT_COMMIT = "9caf6bea2e4b"  # the measures' commit; later reports name theirs in CONTACT_NOTE
LEVELS_COMMIT = "6f01a3868e93"
MACHINE = "2-core VM (AMD EPYC, Zen 3, AVX2); every evaluation with 1 torch thread, two at a time"
ZEN5 = "2-core VM (AMD EPYC, Zen 5, AVX-512); every evaluation with 1 torch thread, two at a time"
LEVELS_COMMAND = (
    "python benchmarks/pad_levels.py --json levels/expert.json; python benchmarks/pad_levels.py [--speeds] "
    "--checkpoint RUN/runs/DECO/checkpoints/step_0002000 [--adapter RUN/runs/DECO.p/adapter] --json "
    "levels/NAME.json (RUN: the contact-oversampling run, or the 120-demonstration one); then python "
    "results/pad-levels/table.py"
)
LEVELS_NOTE = (
    "plug_insert, seeds 100,000-100,011 (the first 12 evaluation seeds); over the control steps where the hand "
    "presses the plug (more than 0.2 N), the right pads' summed reading while the plug slides (its seat spring "
    "slack, after the first 2 mm of travel) and while it is on the seat, as 10th / 50th / 90th percentiles, "
    "and the plug's travel per sliding step; in how many episodes the pusher began to let go (its commanded thumb "
    "rotation past 0.1 rad after the first press) and in how many of them the plug was not yet seated. "
    "The touch expert: its own script with the push changed to the "
    "speed shown (its demonstrations push at 0.4 mm per step), physics only. The policies: the "
    "contact-oversampling run's DECO and DECO.p (results/learning-contact4) and the 120-demonstration run's "
    "DECO.p (results/learning-data120), cameras rendered at 96x128, 4 of 32 actions executed per chunk, "
    "noise seed 0. Outputs in results/pad-levels/levels/ (the 120-demonstration row at bd7ad68, which only "
    "moves a comment)."
)
CONTACT_COMMAND = (
    "deco sim expert --task plug_insert [--blind] --episodes 100 --seed 100000 --out DIR; the 4-action rows "
    "the eval cells of deco bench learning --out runs/cw4t --tasks plug_insert --policies DECO DECO.p DECO.ds "
    "--eval-episodes 100 --demos 40 --contact-weight 4, one --cells pattern per process (the "
    "contact-oversampling run's record and train cells copied in, its demonstrations and checkpoints linked; "
    "train:DECO.ds trained there); the ensemble rows and DECO.ds with touch hidden python "
    "results/pad-levels/eval_cell.py CKPT ADAPTER|- OUT [--ensemble -0.29] [--hide-touch] [--touch-scale "
    "0.45]; then python "
    "results/pad-levels/table.py"
)
CONTACT_NOTE = (
    "plug_insert, the learning benchmark's 100 evaluation seeds (from 100,000). DECO and DECO.p: the "
    "contact-oversampling run (results/learning-contact4: 40 demonstrations, contact weight 4, 2000 steps "
    "each), evaluated again with this commit's reports (every episode the same as before in outcome, steps "
    "and failure). DECO.ds: trained in that recipe (2000 steps at batch 16, from scratch). 'touch hidden': the "
    "same policy given every taxel as zero; 'taxels x 0.45': every taxel the simulator reads scaled by 0.45 "
    "(a diagnostic, results/pad-levels/eval_cell.py --touch-scale 0.45, at 4d83ba2; its report's first-touch "
    "forces are the scaled ones). 'temporal ensemble': a chunk every step, each action the weighted "
    "mean of the plans that cover it, the c-th plan weighted exp(0.29 c) (the newest weigh most: about the "
    "last 4). Touch-downs: the hand presses the plug with more than 0.2 N after a control step that ended "
    "with no contact between them (read at the end of each control step); deep seats: 18.6-25.8 mm, 31 "
    "episodes. Paired: the seeds only this row's policy succeeds on / only the other's, exact McNemar p. "
    "Reports in results/pad-levels/ (cw4t/, ensemble/, experts/): the 4-action DECO and DECO.p rows, the "
    "ensemble rows and DECO.ds's training at 9caf6be (which adds the touch-downs), the experts at aec6f5b and "
    "DECO.ds's evaluations at 6f01a38 (these add benchmarks/pad_levels.py, docstrings and README text, not "
    "what an evaluation computes)."
)
HOLD_COMMIT = "5ee3170"  # the expert that holds; reverted by the next commit
HOLD_COMMAND = (
    "deco sim expert --task plug_insert [--blind] --episodes 100 --seed 100000 --out DIR; deco bench learning "
    "--out runs/dwell --tasks plug_insert --policies DECO DECO.p --contact-weight 4 --eval-episodes 100, one "
    "--cells pattern per process (train:DECO, which records the demonstrations first, then two lanes); then "
    "python results/pad-levels/table.py"
)
HOLD_NOTE = (
    "plug_insert, the learning benchmark's 100 evaluation seeds (from 100,000). Every row with the expert of "
    "5ee3170, which on feeling the seat eases off 0.4 mm and holds the seated plug still for 10 control steps "
    "before it turns its thumb and lets go (the blind expert, its fixed push, the same hold); the policies "
    "trained on its demonstrations in the contact-oversampling recipe (40 demonstrations, contact weight 4, "
    "2000 steps each at batch 16; 4,886 frames; DECO 1750 s with 2 torch threads, DECO.p 16 min with 1). "
    "Columns as in the contact table. Reports in results/pad-levels/hold/."
)
THUMB_COMMIT = "742c6e5"  # the expert whose thumb turns over 12 steps; reverted by c36bf0b
THUMB_COMMAND = (
    "deco sim expert --task plug_insert [--blind] --episodes 100 --seed 100000 --out DIR; deco bench learning "
    "--out runs/thumb --tasks plug_insert --policies DECO DECO.p DECO.p@1 DECO.p@2 --contact-weight 4 "
    "--eval-episodes 100, one --cells pattern per process (train:DECO, which records the demonstrations "
    "first, then two lanes); then python results/pad-levels/table.py"
)
THUMB_NOTE = (
    "plug_insert, the learning benchmark's 100 evaluation seeds (from 100,000). Every row with the expert of "
    "742c6e5, which on feeling the seat eases off one push step and, holding the seated plug still, turns its "
    "thumb over 12 control steps (from 3) before it lifts and lets go (the blind expert, its fixed push, the "
    "same turn); the policies trained on its demonstrations in the contact-oversampling recipe (40 "
    "demonstrations, contact weight 4, 2000 steps each at batch 16; 4,846 frames; DECO 626 s with 2 torch "
    "threads, each DECO.p 8.4-8.6 min with 1, beside another job). DECO.p@1 and @2: the adapter trained "
    "again on the same base with training seeds 1 and 2. Columns as in the contact table. Reports in "
    "results/pad-levels/thumb/."
)
NOISE_COMMIT = "e1221c8"  # adds --action-noise; the expert of every row
NOISE_COMMAND = (
    "deco sim expert --task plug_insert [--blind] --episodes 100 --seed 100000 --out DIR; deco bench learning "
    "--out runs/RUN --tasks plug_insert --policies DECO DECO.p DECO.p@1 DECO.p@2 --contact-weight 4 "
    "--eval-episodes 100 [--action-noise 0.002], one --cells pattern per process (train:DECO, which records "
    "the demonstrations first, then two lanes); then python results/pad-levels/table.py"
)
NOISE_NOTE = (
    "plug_insert, the learning benchmark's 100 evaluation seeds (from 100,000), the expert of this commit "
    "(the one of the contact table). Two runs of the contact-oversampling recipe (40 demonstrations, contact "
    "weight 4, 2000 steps each at batch 16) that differ only in the demonstrations: 'plain', the expert's own "
    "path (4,485 frames); 'noisy', recorded with --action-noise 0.002 (Gaussian noise of 0.002 rad on the "
    "executed arm joints, about 1.1 mm of the palm's height, each draw held 4 control steps, the frames "
    "keeping the expert's actions; 40 of the first 48 seeds kept, 4,498 frames). DECO.p@1 and @2: the "
    "adapter trained again on the same base with training seeds 1 and 2. Columns as in the contact table. "
    "Reports in results/pad-levels/noise/."
)
TAKEOVER_COMMIT = (
    "ba13e59"  # the break rule of every row (IMPACT_FORCE); earlier evaluations re-scored, see the note
)
TAKEOVER_COMMAND = (
    "deco sim expert --task plug_insert [--blind] --episodes 100 --seed 100000 --out DIR; deco bench learning "
    "--out runs/tk1 --tasks plug_insert --policies DECO DECO.p DECO.p@1 DECO.p@2 --contact-weight 4 "
    "--takeover-from runs/cw4b:DECO.p, one --cells pattern per process (the plain run's record cell and "
    "demonstrations copied in; takeover:plug_insert, train:DECO, then two lanes); then python "
    "results/pad-levels/table.py"
)
TAKEOVER_NOTE = (
    "plug_insert, the learning benchmark's 100 evaluation seeds (from 100,000). 'demos': the plain run of the "
    "noise table (runs/cw4b: 40 demonstrations, 4,485 frames, contact weight 4, 2000 steps each at batch 16). "
    "'demos + takeovers': the same demonstrations and 40 expert takeovers from that run's DECO.p at its pads' "
    "first reading (seeds 400,000+, 2,153 frames; recorded at d25fa88's code, uncommitted then), DECO and "
    "the adapters trained again on both in the same recipe at 835d3b0. The break rule of ba13e59 for every row "
    "(a blow that leaves the plug 6 mm past its seat at the end of a control step breaks the pins): the experts, "
    "DECO on the demonstrations and the takeover run's rows with touch hidden evaluated at ba13e59; the other "
    "rows at e1221c8 and 835d3b0, before the rule, in which no episode of theirs had such a blow (their reports' "
    "peak seat forces are at most 12 N wherever they succeeded), so their outcomes are the rule's. Columns as "
    "in the contact table. Reports in results/pad-levels/takeover/."
)
BASELINE_COMMAND = (
    "deco bench learning --out runs/cw4b --tasks plug_insert --policies DECO DECO.p DP DP.t ACT DECO.ds "
    "--contact-weight 4 --eval-episodes 100 [--touch-hidden DP.t DECO.ds], one --cells pattern per process "
    "(the plain run of the noise table, its record, DECO and DECO.p cells kept); then python "
    "results/pad-levels/table.py"
)
BASELINE_NOTE = (
    "plug_insert, the learning benchmark's 100 evaluation seeds (from 100,000); every policy trained on the "
    "plain run's 40 demonstrations (4,485 frames) with contact weight 4 for 2000 steps at batch 16. DP "
    "(sim-small-dp: ResNet-18 per view with spatial softmax, the 1-D U-Net, DDPM, 10 DDIM steps), DP.t "
    "(sim-small-dp-t: DP with DECO's taxel encoder in its global condition), ACT (sim-small-act) and DECO.ds "
    "(touch from scratch) trained at 493a149 (DP) and ba13e59 (the rest), each with 2 torch threads. 'the "
    "old break rule': DP evaluated at 493a149, when only a seat force above 8 N for two control steps in a "
    "row broke the pins; every other row under ba13e59's rule (or with outcomes it leaves unchanged: DECO.p, "
    "as the takeover table's note). Columns as in the contact table. Reports in results/pad-levels/takeover/."
)
DRY_COMMIT = "1ba660e"  # dry friction and the expert's one-frame rule: the task and expert of every row
DRY_COMMAND = (
    "deco sim expert --task plug_insert [--blind] --episodes 100 --seed 100000 --out DIR; deco bench learning "
    "--out runs/dry --tasks plug_insert --policies DECO DECO.p DECO.p@1 DECO.p@2 DP DP.t --contact-weight 4 "
    "--eval-episodes 100 [--touch-hidden DECO.p DECO.p@1 DECO.p@2 DP.t], one --cells pattern per process "
    "(train:DECO, which records the demonstrations first, then two lanes); the value-resolving rows the same "
    "recipe in runs/dry2 (runs/dry's record and DECO cells copied in, its demonstrations and DECO linked) with "
    "sim-small-p given tactile_value_scale=1000 and tactile_region_embedding=True; then python "
    "results/pad-levels/table.py"
)
DRY_NOTE = (
    "plug_insert, the learning benchmark's 100 evaluation seeds (from 100,000), with the task and expert of "
    "1ba660e: the bore's friction is dry (0.5-1.0 N at every sliding speed) and the expert stops on one frame "
    "above SEAT_LEVEL (2 N). The contact-oversampling recipe: 40 demonstrations (3,977 frames), contact weight "
    "4, 2000 steps each at batch 16. DECO trained with 2 torch threads (31 min of CPU), each adapter with 1 "
    "(12-13 min), DP and DP.t as the baselines table's; DECO.p@1 and @2: the adapter trained again on the same "
    "base with training seeds 1 and 2. 'value-resolving taxel tokens': the adapter's taxel features multiplied "
    "by 1000 before their sinusoid (tactile_value_scale; the paper's 1 leaves the tokens of a sliding and a "
    "seated palm under 1% apart) and a learned embedding per region, trained on the same base. The blind expert with the hammer blow (its sweep also tries each depth "
    "as one control step's push and straight back up) at 31c6580. Every other run at "
    "1ba660e but the value-resolving adapter, at c70be5c (which adds tactile_value_scale) with sim-small-p "
    "edited as above (uncommitted). Columns as in the contact table. Reports in results/pad-levels/dry/."
)
SLAM_COMMIT = "eca17b1"  # SLAM_SPEED and the blind sweep's speeds: the task of every row
SLAM_COMMAND = (
    "deco sim expert --task plug_insert [--blind] --episodes 100 --seed 100000 --out DIR; deco bench learning "
    "--out runs/slam --tasks plug_insert --policies DECO DECO.p DECO.p@1 DECO.p@2 DP DP.t ACT --contact-weight 4 "
    "--eval-episodes 100 --touch-hidden DECO.p DECO.p@1 DECO.p@2 DP.t (runs/dry's record and train cells copied "
    "in, its demonstrations and checkpoints linked; ACT trained there); the seat-hold rows deco bench learning "
    "--out runs/hold --tasks plug_insert --policies DECO DECO.p DECO.p@1 DECO.p@2 --contact-weight 4 "
    "--eval-episodes 100 at e92bcbb, one --cells pattern per process (train:DECO, which records the "
    "demonstrations first, then two lanes); the 8000-step rows deco bench learning --out runs/long8k --tasks "
    "plug_insert --policies DECO DECO.p --contact-weight 4 --eval-episodes 100 --steps 2000 --plugin-steps 8000 "
    "(runs/dry's record and DECO cells copied in); then python results/pad-levels/table.py"
)
SLAM_MACHINE = (
    "2-core VM (AMD EPYC, Zen 5, AVX-512); every training and evaluation with 1 torch thread, two or three "
    "at a time"
)
SLAM_NOTE = (
    "plug_insert, the learning benchmark's 100 evaluation seeds (from 100,000), with the pins breaking when the "
    "plug moves down on its seat faster than SLAM_SPEED (0.2 m/s; eca17b1) besides the earlier rules. Rows "
    "'slam rule': runs/dry's demonstrations (40, 3,977 frames) and trained policies (the dry table's recipe), "
    "evaluated again at eca17b1, nothing retrained; ACT (sim-small-act) trained on the same demonstrations, "
    "2000 steps at batch 16 with contact weight 4, at d4c4951. 'DECO.p, 8000 steps': the adapter trained 8000 "
    "steps on the same base (--plugin-steps 8000, the learning rate's schedule over 8000; 2000 steps at "
    "17aa539, resumed at d4c4951; held-out loss 0.01119 against the 2000-step adapter's 0.01468), evaluated at "
    "d4c4951. The touch expert at d4c4951, the blind expert at "
    "e92bcbb (the same blind script). Rows 'seat hold': the expert of e92bcbb, which holds the plug on its seat "
    "for 6 control steps before it eases off and lets go (reverted by d4c4951), 40 new demonstrations (4,193 "
    "frames), DECO and three adapters on it trained as in the dry table, DECO with 1 torch thread beside two "
    "other jobs (22 min). Columns as in the contact table. Reports in results/pad-levels/slam/."
)

if __name__ == "__main__":
    main()
