"""Rewrite a results table in README.md or docs/*.md from a run's JSON, with the commit the numbers came from.

    python benchmarks/readme_tables.py NAME RUN.json                # rewrite the block NAME where it is
    python benchmarks/readme_tables.py NAME RUN.json --check        # exit 1 if the block is not up to date
    python benchmarks/readme_tables.py NAME RUN.json --readme OTHER.md

Without --readme the block is looked for in README.md and in docs/*.md (the learning benchmark's logbook,
docs/experiments.md, holds the tables of earlier runs); it must be in exactly one of them. A document holds
one block per table, between two marker lines; everything between them is replaced:

    <!-- results:NAME -->
    ...generated table and provenance line...
    <!-- /results:NAME -->

RUN.json (one JSON object; paths in it are relative to the JSON file's folder):

    {
      "commit": "40b4186...",      required: `git rev-parse HEAD` of the code that produced the numbers,
                                   with "-dirty" appended when its tree had uncommitted changes
      "date": "2026-12-13",        optional: when it ran
      "machine": "2-core VM, ...", optional: where it ran
      "command": "deco quickstart",optional: what produced the numbers
      "note": "...",               optional: one paragraph printed under the table

      and either a plain table:
      "columns": ["policy", "success", ...],        the header cells
      "align": ["left", "right", ...],              optional, per column: left, right or center
      "rows": [["DECO", "12/20", ...],              a row is a list with one cell per column,
               {"policy": "DECO.p", ...}]           or an object keyed by column name ("" where absent)

      or evaluation reports, one row each:
      "evals": [{"label": "DECO, vision (`sim-small`)",
                 "eval_info": "eval/vision/eval_info.json",   the file `deco eval` writes, or instead
                 "summary": {...},                            its "summary" object inline
                 "extra": {"trainable params": 22514268}}]    optional, more columns (same keys in every row)
      "outcomes": true             optional, with "evals": after the extra columns, how the episodes
                                   failed, how many touched anything (and the palm's median speed then)
                                   and the share of steps the servo limit slowed, from each summary
    }

Cells: strings as written (Markdown allowed), integers with thousands separators, floats with 4
significant digits, booleans as yes/no, null as empty. An `evals` row gives: the label, success k/n (rate),
the Wilson 95% interval, one k/n column per stage (counted by `deco eval`), then the extra columns.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

_ALIGN = {"left": "---", "right": "---:", "center": ":---:"}


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return f"{value:,}"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value).replace("|", "\\|").replace("\n", " ")


def markdown_table(
    columns: Sequence[str], rows: Sequence[Sequence[Any] | Mapping[str, Any]], align=None
) -> str:
    """A Markdown table; each row a list (one cell per column) or a mapping keyed by column name."""
    if not columns:
        raise ValueError("a table needs at least one column")
    align = list(align or ["left"] * len(columns))
    if len(align) != len(columns) or any(a not in _ALIGN for a in align):
        raise ValueError(f"align must give one of {sorted(_ALIGN)} per column ({len(columns)}), got {align}")
    lines = [
        "| " + " | ".join(_cell(c) for c in columns) + " |",
        "|" + "|".join(_ALIGN[a] for a in align) + "|",
    ]
    for i, row in enumerate(rows):
        if isinstance(row, Mapping):
            unknown = sorted(set(row) - set(columns))
            if unknown:
                raise ValueError(f"row {i} has keys {unknown} that are not columns {list(columns)}")
            cells = [row.get(c) for c in columns]
        else:
            cells = list(row)
            if len(cells) != len(columns):
                raise ValueError(f"row {i} has {len(cells)} cells for {len(columns)} columns: {cells}")
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(lines)


def outcome_columns(summary: Mapping[str, Any]) -> dict[str, str]:
    """How one evaluation's episodes ended beyond success: failures, contact, servo-limited steps."""
    contact = summary.get("contact")  # absent from reports whose episodes did not record contacts
    touched = ""
    if contact is not None:
        speed = contact["first_touch_speed_median"]
        touched = f"{contact['touched_episodes']}" + (f", {speed:.1f} mm/step" if speed is not None else "")
    steps = summary["mean_steps"] * summary["episodes"]
    return {
        "failures": ", ".join(f"{k} {v}" for k, v in sorted(summary["failures"].items())) or "none",
        "touched (median speed at first touch)": touched,
        "steps slowed": f"{100 * summary['rate_limited_steps'] / steps:.1f}%" if steps else "",
    }


def eval_table(
    evals: Sequence[Mapping[str, Any]], base: Path, outcomes: bool = False
) -> tuple[list[str], list[list[Any]], list[str]]:
    """Columns, rows and alignment of a table with one row per evaluation report (with `outcomes`, the
    columns of `outcome_columns` after the extra ones)."""
    if not evals:
        raise ValueError('"evals" is empty')
    summaries, extras = [], []
    for i, e in enumerate(evals):
        if "label" not in e:
            raise ValueError(f'evals[{i}] has no "label"')
        if "summary" in e:
            summary = e["summary"]
        elif "eval_info" in e:
            path = base / e["eval_info"]
            summary = json.loads(path.read_text())["summary"]
        else:
            raise ValueError(f'evals[{i}] ({e["label"]}) needs "eval_info" (a path) or "summary"')
        summaries.append(summary)
        extras.append({**(e.get("extra") or {}), **(outcome_columns(summary) if outcomes else {})})
        if list(extras[-1]) != list(extras[0]):
            raise ValueError(
                f"evals[{i}] has extra columns {list(extras[-1])}, evals[0] has {list(extras[0])}"
            )
    extra_keys = list(extras[0])
    stages = [s["name"] for s in summaries[0]["per_stage"]]
    for e, s in zip(evals, summaries):
        if [p["name"] for p in s["per_stage"]] != stages:
            raise ValueError(
                f"{e['label']}: stages {[p['name'] for p in s['per_stage']]} differ from {stages}"
            )
    tasks = sorted({s["task"] for s in summaries})
    episodes = sorted({s["episodes"] for s in summaries})
    what = f"policy ({', '.join(tasks)}, {'/'.join(map(str, episodes))} episodes)"
    columns = [what, "success", "Wilson 95%", *stages, *extra_keys]
    align = ["left", "left", "left", *["left"] * len(stages), *["right"] * len(extra_keys)]
    rows = []
    for e, s, extra in zip(evals, summaries, extras):
        n, k = s["episodes"], s["successes"]
        lo, hi = s["ci95"]
        row = [e["label"], f"{k}/{n} ({k / n:.0%})" if n else "0/0", f"[{lo:.0%}, {hi:.0%}]"]
        row += [f"{p['reached']}/{n}" for p in s["per_stage"]]
        row += [extra[key] for key in extra_keys]
        rows.append(row)
    return columns, rows, align


def render_block(run: Mapping[str, Any], name: str, run_path: str, base: Path) -> str:
    """The text between the markers of block `name`: the table, the note and where the numbers came from."""
    commit = run.get("commit")
    if not isinstance(commit, str) or not re.fullmatch(r"[0-9a-f]{7,40}(-dirty)?", commit):
        raise ValueError(f'{run_path}: "commit" must be a git commit hash (7-40 hex digits), got {commit!r}')
    if "evals" in run:
        columns, rows, align = eval_table(run["evals"], base, outcomes=bool(run.get("outcomes")))
    elif "columns" in run and "rows" in run:
        columns, rows, align = run["columns"], run["rows"], run.get("align")
    else:
        raise ValueError(f'{run_path}: needs "columns" and "rows", or "evals"; it has {sorted(run)}')
    parts = [markdown_table(columns, rows, align)]
    if run.get("note"):
        parts.append(str(run["note"]))
    where = ", ".join(str(run[k]) for k in ("date", "machine") if run.get(k))
    how = f" by `{run['command']}`" if run.get("command") else ""
    sha, dirty = commit.removesuffix("-dirty"), commit.endswith("-dirty")
    short = sha[:12] + ("-dirty" if dirty else "")
    parts.append(
        f"<sub>Produced{how} at commit `{short}`{f' ({where})' if where else ''}; table written by "
        f"`python benchmarks/readme_tables.py {name} {Path(run_path).name}`.</sub>"
    )
    return "\n\n".join(parts)


def replace_block(text: str, name: str, content: str) -> str:
    """`text` with the lines between `<!-- results:NAME -->` and `<!-- /results:NAME -->` set to `content`."""
    begin, end = f"<!-- results:{name} -->", f"<!-- /results:{name} -->"
    lines = text.split("\n")
    starts = [i for i, line in enumerate(lines) if line.strip() == begin]
    ends = [i for i, line in enumerate(lines) if line.strip() == end]
    if len(starts) != 1 or len(ends) != 1 or ends[0] < starts[0]:
        known = sorted(set(re.findall(r"<!-- results:([\w.-]+) -->", text)))
        raise ValueError(
            f"need exactly one {begin!r} line followed by one {end!r} line; found {len(starts)} and "
            f"{len(ends)}. Blocks in the file: {known or 'none'}"
        )
    return "\n".join([*lines[: starts[0] + 1], "", content, "", *lines[ends[0] :]])


def find_document(root: Path, name: str) -> Path:
    """The one file of README.md and docs/*.md under `root` that has the block `name`'s opening marker."""
    begin = f"<!-- results:{name} -->"
    candidates = [root / "README.md", *sorted((root / "docs").glob("*.md"))]
    found = [f for f in candidates if f.is_file() and begin in f.read_text().split("\n")]
    if len(found) != 1:
        where = ", ".join(str(f.relative_to(root)) for f in found) or "none of them"
        raise ValueError(
            f"block {name!r} must be in exactly one of README.md and docs/*.md; found in {where}"
        )
    return found[0]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("name", help="block name: the README's <!-- results:NAME --> ... <!-- /results:NAME -->")
    p.add_argument("run", type=Path, help="the run's JSON (format in this script's docstring)")
    p.add_argument(
        "--readme",
        type=Path,
        default=None,
        help="the file with the block (default: README.md or docs/*.md, where it is)",
    )
    p.add_argument("--check", action="store_true", help="change nothing; exit 1 if the block is out of date")
    args = p.parse_args(argv)
    try:
        run = json.loads(args.run.read_text())
        content = render_block(run, args.name, str(args.run), args.run.resolve().parent)
        if args.readme is None:
            args.readme = find_document(Path(__file__).resolve().parents[1], args.name)
        old = args.readme.read_text()
        new = replace_block(old, args.name, content)
    except (OSError, ValueError, KeyError, TypeError) as err:
        print(f"readme_tables: {err}", file=sys.stderr)
        return 2
    if args.check:
        if new != old:
            print(f"readme_tables: block {args.name!r} of {args.readme} is out of date", file=sys.stderr)
            return 1
        return 0
    if new != old:
        tmp = args.readme.with_name(f".{args.readme.name}.tmp")
        tmp.write_text(new)
        tmp.replace(args.readme)
    print(f"{args.readme}: block {args.name!r} {'rewritten' if new != old else 'already up to date'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
