"""Whether what a policy did follows what only touch reveals: per episode, the hidden parameter the task drew
against what the policy did to it, from `deco eval` (or `deco sim expert --out`) reports.

    python benchmarks/touch_tracking.py EVAL_INFO.json [EVAL_INFO.json ...] [--x NAME] [--y NAME] [--bins 3]
        [--labels NAME ...] [--markdown TABLE.md] [--json OUT.json]

The reports' episodes carry `drawn` (`Task.drawn`) and `measures` (`Task.measures`). The defaults per task:

- `plug_insert`: how deep the seat lies (mm) against how deep the plug went (mm). A hand that stops when
  its pads feel the seat pushes as deep as the seat lies, a slope near 1; one that cannot feel it pushes
  to a depth of its own wherever the seat lies, a slope near 0 (its travel follows the seat only where a
  shallow seat stops the plug first);
- `lid_press`: the stop's stiffness (log10 N/m) against how far past the stop the lid went (mm). A hand that
  feels the latch's force presses a soft stop much deeper than a stiff one; a blind hand's fixed press goes
  somewhat deeper on a soft stop too (its servo gives way on a stiff one), so compare with the blind
  expert's slope, not with 0. `--y peak_press_force` is the cleaner reading there: flat with touch (the
  band's force on every stop), rising with the stiffness without it.

Compare a policy with the touch expert (`deco sim expert --task T --seed 100000 --out DIR`) and the blind
expert (`--blind`) on the same seeds.

Success counts say whether a policy did the task; this says whether its push depended on the hidden depth
at all, episode by episode, which is what an adapter that reads the pads should add to a vision base that
cannot. Per report: the least-squares slope of y on x with a bootstrap 95% interval (episodes resampled,
seeded), Pearson's r, and per equal-width bin of x the episodes, their median y and their successes.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

# task: (x name, y name, how x is shown, how y is shown)
DEFAULTS = {
    "plug_insert": ("seat_depth", "deepest_travel", "mm", "mm"),
    "lid_press": ("stop_stiffness", "deepest_past_stop", "log10", "mm"),
}
SCALES = {"mm": lambda v: 1000.0 * v, "log10": np.log10, "raw": lambda v: v}
BOOTSTRAP = 2000


def slope(x: np.ndarray, y: np.ndarray) -> float:
    dx = x - x.mean()
    return float((dx * (y - y.mean())).sum() / (dx * dx).sum())


def bootstrap_slope(
    x: np.ndarray, y: np.ndarray, draws: int = BOOTSTRAP, seed: int = 0
) -> tuple[float, float]:
    """The 2.5% and 97.5% quantiles of the slope over episode resamples (resamples with one x skipped)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(draws):
        i = rng.integers(0, len(x), len(x))
        if np.ptp(x[i]) > 0:
            out.append(slope(x[i], y[i]))
    lo, hi = np.quantile(out, [0.025, 0.975])
    return float(lo), float(hi)


def values(episodes: list[dict], x_name: str, y_name: str, x_scale: str, y_scale: str):
    """Per episode: x (drawn), y (measured), success; a clear error for reports that lack them."""
    missing = [
        e["seed"] for e in episodes if x_name not in e.get("drawn", {}) or y_name not in e.get("measures", {})
    ]
    if missing:
        raise SystemExit(
            f"{len(missing)} episodes (seeds {missing[:3]}...) lack drawn[{x_name!r}] or measures[{y_name!r}]: "
            "reports written before the simulator recorded them, or another task's names (--x, --y)"
        )
    x = SCALES[x_scale](np.array([e["drawn"][x_name] for e in episodes], dtype=np.float64))
    y = SCALES[y_scale](np.array([e["measures"][y_name] for e in episodes], dtype=np.float64))
    ok = np.array([bool(e["success"]) for e in episodes])
    if len(x) < 3 or np.ptp(x) == 0:
        raise SystemExit(f"need at least 3 episodes with different {x_name}; got {len(x)}")
    return x, y, ok


def tracking(x: np.ndarray, y: np.ndarray, ok: np.ndarray, edges: np.ndarray) -> dict:
    """The slope, its interval, r, and per bin (between `edges`) the median y and the successes."""
    lo, hi = bootstrap_slope(x, y)
    r = float(np.corrcoef(x, y)[0, 1]) if np.ptp(y) > 0 else 0.0
    bins = len(edges) - 1
    which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, bins - 1)
    rows = []
    for k in range(bins):
        sel = which == k
        rows.append(
            {
                "range": [float(edges[k]), float(edges[k + 1])],
                "episodes": int(sel.sum()),
                "median_y": float(np.median(y[sel])) if sel.any() else None,
                "successes": int(ok[sel].sum()),
            }
        )
    return {"episodes": len(x), "slope": slope(x, y), "ci95": [lo, hi], "r": r, "bins": rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("reports", nargs="+", type=Path, help="eval_info.json files (one task)")
    ap.add_argument("--x", default=None, help="the drawn parameter (default per task)")
    ap.add_argument("--y", default=None, help="the measure (default per task)")
    ap.add_argument("--x-scale", choices=sorted(SCALES), default=None)
    ap.add_argument("--y-scale", choices=sorted(SCALES), default=None)
    ap.add_argument("--bins", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    ap.add_argument(
        "--labels", nargs="+", default=None, help="a name per report for --markdown (default: paths)"
    )
    ap.add_argument("--markdown", type=Path, default=None, help="also write a table, a row per report")
    args = ap.parse_args()
    if args.bins < 1:
        raise SystemExit("--bins must be at least 1")
    if args.labels is not None and len(args.labels) != len(args.reports):
        raise SystemExit(f"--labels gives {len(args.labels)} names for {len(args.reports)} reports")
    if len(set(map(str, args.reports))) != len(args.reports):
        raise SystemExit("a report is given twice")
    reports = {str(p): json.loads(p.read_text()) for p in args.reports}
    tasks = {r["summary"]["task"] for r in reports.values()}
    if len(tasks) != 1:
        raise SystemExit(f"the reports are of several tasks: {sorted(tasks)}")
    task = tasks.pop()
    default = DEFAULTS.get(task, (None, None, "raw", "raw"))
    x_name, y_name = args.x or default[0], args.y or default[1]
    if x_name is None or y_name is None:
        raise SystemExit(f"no default pair for {task!r}: give --x and --y")
    x_scale = args.x_scale or (default[2] if x_name == default[0] else "raw")
    y_scale = args.y_scale or (default[3] if y_name == default[1] else "raw")
    print(f"{task}: {y_name} ({y_scale}) against {x_name} ({x_scale})")
    out = {"task": task, "x": x_name, "y": y_name, "x_scale": x_scale, "y_scale": y_scale, "reports": {}}
    data = {path: values(r["episodes"], x_name, y_name, x_scale, y_scale) for path, r in reports.items()}
    every_x = np.concatenate([x for x, _, _ in data.values()])
    edges = np.linspace(every_x.min(), every_x.max(), args.bins + 1)  # the same bins for every report
    for path, (x, y, ok) in data.items():
        t = tracking(x, y, ok, edges)
        out["reports"][path] = t
        lo, hi = t["ci95"]
        print(
            f"{path}: {t['episodes']} episodes, slope {t['slope']:.2f} [{lo:.2f}, {hi:.2f}], r {t['r']:.2f}, "
            f"{sum(b['successes'] for b in t['bins'])} successes"
        )
        for b in t["bins"]:
            med = "-" if b["median_y"] is None else f"{b['median_y']:.1f}"
            print(
                f"  {x_name} {b['range'][0]:7.2f} .. {b['range'][1]:<7.2f} {b['episodes']:4d} episodes: "
                f"median {y_name} {med}, {b['successes']} successes"
            )
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    if args.markdown:
        labels = args.labels or [str(p) for p in args.reports]
        args.markdown.write_text(markdown(out, labels))


def markdown(out: dict, labels: list[str]) -> str:
    """A row per report: the slope with its interval, r, and per bin of x the median y and the successes."""
    first = next(iter(out["reports"].values()))
    unit = {"mm": " mm", "log10": " (log10)", "raw": ""}
    bins = [
        f"{out['x']} {b['range'][0]:.1f}-{b['range'][1]:.1f}{unit[out['x_scale']]}" for b in first["bins"]
    ]
    head = ["policy", "episodes", f"slope of {out['y']} on {out['x']} [95%]", "r", *bins]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    for label, t in zip(labels, out["reports"].values()):
        lo, hi = t["ci95"]
        cells = [
            "-"
            if b["median_y"] is None
            else f"{b['median_y']:.1f}{unit[out['y_scale']]}, {b['successes']}/{b['episodes']}"
            for b in t["bins"]
        ]
        lines.append(
            f"| {label} | {t['episodes']} | {t['slope']:.2f} [{lo:.2f}, {hi:.2f}] | {t['r']:.2f} | "
            + " | ".join(cells)
            + " |"
        )
    note = f"Per bin of {out['x']}: the median {out['y']}, and the successes of the bin's episodes."
    return "\n".join(lines) + "\n\n" + note + "\n"


if __name__ == "__main__":
    main()
