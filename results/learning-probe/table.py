"""The logbook's `probe`, `probe-classes` and `probe-first` tables: the learning benchmark on `probe_button`.

    python results/learning-probe/table.py     # writes the three *.readme.json
    python benchmarks/readme_tables.py probe results/learning-probe/probe.readme.json
    python benchmarks/readme_tables.py probe-classes results/learning-probe/probe-classes.readme.json
    python benchmarks/readme_tables.py probe-first results/learning-probe/first/probe-first.readme.json
    python benchmarks/readme_tables.py probe-third results/learning-probe/third/probe-third.readme.json
    python benchmarks/readme_tables.py probe-fifth results/learning-probe/fifth/probe-fifth.readme.json
    python benchmarks/readme_tables.py probe-sixth results/learning-probe/sixth/probe-sixth.readme.json
    python benchmarks/readme_tables.py probe-sixth-own-noise \
        results/learning-probe/sixth-own-noise/probe-sixth-own-noise.readme.json
    python benchmarks/readme_tables.py probe-seventh results/learning-probe/seventh/probe-seventh.readme.json
    python benchmarks/readme_tables.py probe-one-hand results/learning-probe/one-hand/probe-one-hand.readme.json
    python benchmarks/readme_tables.py probe-decision results/learning-probe/probe-decision.readme.json
    python benchmarks/readme_tables.py probe-from-read results/learning-probe/probe-from-read.readme.json

This folder holds runs/probe2's cells, evaluation reports and training metrics (60 demonstrations of
`probe_button` at ee152ba; DECO, DECO.p on it, DECO.p-blind on it; every policy on the same 100 evaluation
seeds from 100,000, DECO.p once more with its taxels hidden) and the experts' reports on those seeds;
first/ the same of runs/probe, on the task's first design (2640bd7: smaller targets drawn over 8-10 cm);
third/ of runs/probe3, at the third (d3e0bef: the left hand leaves for its button at once after the read);
fourth/ of runs/probe4 (a13652e: the classes 5x apart at up to 21 N; stopped after its vision base);
fifth/ of runs/probe5 (5985599: the forces small, 0.2-5.4 N, and 4-6x apart); sixth/ of runs/probe6 (143ee77:
the left hand waits behind a place along the row drawn per episode), evaluated as every run before it with the
same sampler noise in every episode, and sixth-own-noise/ the same checkpoints evaluated with each episode's
noise its own (5b8fcc2, runs/probe6n); seventh/ of runs/probe7 (968cc85: the sixth design's demonstrations,
DECO and DECO.p trained with noise of 0.3 of each joint's spread on the observed state); one-hand/ of
runs/probe8 (f37deb2, the task's seventh design: the right hand that probes the sample presses the button
itself, the buttons standing around the sample). Each decision/ holds
`decision.py`'s reports: which button each policy's chunks head for from the expert's own state at its read;
one-hand/from_read/ holds `from_read.py`'s: the expert drives to its read, the policy finishes the episode
(from_read_fresh/: the same on 100 seeds from 500,000, which no other run used); sixth-own-noise/from_read/
the same on the sixth design's checkpoints (runs/probe6, run with the code of 968cc85), and its left_held/
`from_read.py --hold-left`'s: the policy drives throughout, its left hand the expert's until the read.
`probe` and `probe-first` have a row per evaluation with its stages and outcomes; `probe-classes` splits
each evaluation of both runs by the sample's drawn class, which says whether a policy's successes follow
what it felt.
"""

from __future__ import annotations

import importlib.util
import itertools
import json
from pathlib import Path

HERE = Path(__file__).parent
TASK = "probe_button"
CLASSES = ("soft", "medium", "hard")
EXPERTS = [
    ("touch expert", HERE / "experts" / "expert_probe_button" / "eval_info.json"),
    ("touch-blind expert", HERE / "experts" / "blind_probe_button" / "eval_info.json"),
]
# row label, the evaluation folder (under the run's folder), its training cell's policy. unclamped/: the
# evaluation before --clamp-state (the same checkpoint, the observed state as it came); n16/: the same
# checkpoints by `deco eval --n-action-steps 16 --clamp-state` on the evaluation seeds; fresh/: the same on
# 100 seeds from 500,000, which no other run used
POLICIES = [
    ("DECO", "evals/DECO", "DECO"),
    ("DECO.p", "evals/DECO.p", "DECO.p"),
    ("DECO.p, touch hidden", "evals/DECO.p-touch-hidden", "DECO.p"),
    ("DECO.p-blind", "evals/DECO.p-blind", "DECO.p-blind"),
    ("DECO, state not clamped", "unclamped/evals/DECO", "DECO"),
    ("DECO, 16 actions per chunk", "n16/DECO", "DECO"),
    ("DECO.p, 16 actions per chunk", "n16/DECO.p", "DECO.p"),
    ("DECO.p, 16 actions per chunk, touch hidden", "n16/DECO.p-touch-hidden", "DECO.p"),
    ("DECO, 16 actions per chunk, seeds from 500,000", "fresh/DECO", "DECO"),
    ("DECO.p, 16 actions per chunk, seeds from 500,000", "fresh/DECO.p", "DECO.p"),
]


# `decision.py`'s reports under DESIGN/decision/: row label, report name
DESIGNS = ("third", "fourth", "fifth", "one-hand")
DECISIONS = [
    ("DECO", "DECO"),
    ("DECO.p", "DECO.p"),
    ("DECO.p, touch hidden", "DECO.p-touch-hidden"),
    ("DECO.p-blind", "DECO.p-blind"),
]


def load(path: Path):
    """Another results folder's table script, as a module."""
    spec = importlib.util.spec_from_file_location(f"{path.parent.name}_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def reports(home: Path = HERE) -> list[tuple[str, Path, str | None]]:
    """(row label, evaluation report, training cell's policy or None for an expert) of every row that ran."""
    rows = [(label, home / path.relative_to(HERE), None) for label, path in EXPERTS]
    rows += [(label, home / folder / TASK / "eval_info.json", cell) for label, folder, cell in POLICIES]
    return [r for r in rows if r[1].is_file()]


def params(home: Path, policy: str | None) -> str:
    if policy is None:
        return ""
    cell = json.loads((home / "cells" / f"train__{policy}.json").read_text())
    return f"{cell['params_trainable']:,}"


def by_class(path: Path) -> list[str]:
    """Successes per drawn class, then the failures' kinds, of one evaluation report."""
    episodes = json.loads(path.read_text())["episodes"]
    cells = []
    for c in range(len(CLASSES)):
        mine = [e for e in episodes if int(e["drawn"]["stiffness_class"]) == c]
        cells.append(f"{sum(e['success'] for e in mine)}/{len(mine)}")
    failures: dict[str, int] = {}
    for e in episodes:
        if not e["success"]:
            kind = e["failure"] or "timeout"
            failures[kind] = failures.get(kind, 0) + 1
    cells.append(", ".join(f"{k} {v}" for k, v in sorted(failures.items())) or "none")
    cells.append(first_pressed(episodes))
    return cells


def first_pressed(episodes: list[dict]) -> str:
    """The first button pressed (soft / medium / hard / none) by drawn class, 'soft; medium; hard'; blank for
    reports from before the task measured it (5169609)."""
    if not all("first_button" in e.get("measures", {}) for e in episodes):
        return ""
    parts = []
    for c in range(len(CLASSES)):
        pressed = [
            int(e["measures"]["first_button"]) for e in episodes if int(e["drawn"]["stiffness_class"]) == c
        ]
        parts.append("/".join(str(pressed.count(b)) for b in (0, 1, 2, -1)))
    return "; ".join(parts)


def main() -> None:
    write = load(HERE.parent / "learning-current" / "table.py").write
    runs = {
        "probe": (HERE, ""),
        "probe-first": (HERE / "first", ", first design"),
        "probe-third": (HERE / "third", ", third design"),
        "probe-fifth": (HERE / "fifth", ", fifth design"),
        "probe-sixth": (HERE / "sixth", ", sixth design, same noise"),
        "probe-sixth-own-noise": (HERE / "sixth-own-noise", ", sixth design"),
        "probe-seventh": (HERE / "seventh", ", state noise"),
        "probe-one-hand": (HERE / "one-hand", ", one-hand design"),
    }
    split = []
    for name, (home, suffix) in runs.items():
        if not home.is_dir():  # a run not copied here yet
            continue
        rows = [
            {
                "label": label,
                "eval_info": str(path.relative_to(home)),
                "extra": {"trainable params": params(home, cell)},
            }
            for label, path, cell in reports(home)
        ]
        write(name, {"evals": rows, "outcomes": True}, home)
        split += [[label + suffix, *by_class(path)] for label, path, _ in reports(home)]
    columns = [
        "policy",
        *(f"{c} samples" for c in CLASSES),
        "failures",
        "first press (soft/medium/hard/none) of soft; medium; hard samples",
    ]
    align = ["left", "right", "right", "right", "left", "left"]
    write("probe-classes", {"columns": columns, "align": align, "rows": split}, HERE)
    write("probe-decision", decisions(), HERE)
    write("probe-from-read", from_reads(), HERE)


def decisions() -> dict:
    """`decision.py`'s reports as rows: per drawn class, the chunks heading for each button or waiting."""
    rows = []
    for design in DESIGNS:
        for label, name in DECISIONS:
            path = HERE / design / "decision" / f"{name}.json"
            if not path.is_file():
                continue
            summary = json.loads(path.read_text())["summary"]
            for c, counts in enumerate(summary["confusion_class_by_choice"]):
                head = f"{label}, {design} design" if c == 0 else ""
                rows.append([head, CLASSES[c], *(f"{k}/{sum(counts)}" for k in counts)])
            rows.append(["", "right button", summary["right_button"], "", "", ""])
    columns = ["policy", "drawn class", "soft button", "medium button", "hard button", "waits"]
    return {"columns": columns, "align": ["left", "left", "right", "right", "right", "right"], "rows": rows}


def from_reads() -> dict:
    """`from_read.py`'s reports as rows: successes, then the first button pressed per drawn class."""
    rows = []
    runs = [
        ("one-hand/from_read", ""),
        ("one-hand/from_read_fresh", ", seeds from 500,000"),
        ("sixth-own-noise/from_read", ", sixth design"),
        ("sixth-own-noise/left_held", ", sixth design, the policy driving, its left hand held"),
    ]
    for (folder, suffix), (label, name) in itertools.product(runs, DECISIONS):
        path = HERE / folder / f"{name}.json"
        if not path.is_file():
            continue
        label += suffix
        summary = json.loads(path.read_text())["summary"]
        confusion = summary["confusion_class_by_first_button"]
        firsts = ["/".join(map(str, counts)) for counts in confusion]
        right = sum(counts[c] for c, counts in enumerate(confusion))
        rows.append([label, summary["successes"], *firsts, f"{right}/{sum(map(sum, confusion))}"])
    columns = [
        "policy (from the expert's read; the one-hand design unless the row says)",
        "success",
        *(f"first press of {c} samples (soft/medium/hard/none)" for c in CLASSES),
        "right button first",
    ]
    return {"columns": columns, "align": ["left", "right", "left", "left", "left", "right"], "rows": rows}


if __name__ == "__main__":
    main()
