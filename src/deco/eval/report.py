"""Evaluation reports: success rate with its Wilson 95% interval, per-stage success, failure kinds.

`write_report` writes `eval_info.json` (machine-readable: the summary and every episode) and
`summary.md` (the same table `deco eval` prints) into one folder, each atomically.
"""

from __future__ import annotations

import math
import statistics
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from deco import atomic
from deco.eval.rollout import EpisodeResult


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (95% by default); (0, 1) when n == 0."""
    if n <= 0:
        return 0.0, 1.0
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, {n}], got {successes}")
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def paired_outcomes(a: Mapping[int, bool], b: Mapping[int, bool]) -> dict[str, Any]:
    """Two policies' successes on the same seeds (seed -> success each): how many seeds both, only `a` and
    only `b` succeed on, and the exact two-sided McNemar p-value (a sign test on the seeds where they
    differ: how likely so lopsided a split is if neither policy is better). Seeds run by one only are
    refused: a paired comparison needs the same episodes."""
    if set(a) != set(b):
        missing = sorted(set(a) ^ set(b))
        raise ValueError(f"paired outcomes need the same seeds; {len(missing)} differ, e.g. {missing[:5]}")
    both = sum(1 for s in a if a[s] and b[s])
    only_a = sum(1 for s in a if a[s] and not b[s])
    only_b = sum(1 for s in a if b[s] and not a[s])
    n, k = only_a + only_b, min(only_a, only_b)
    p = min(1.0, 2 * sum(math.comb(n, i) for i in range(k + 1)) / 2**n) if n else 1.0
    return {"seeds": len(a), "both": both, "only_a": only_a, "only_b": only_b, "p_mcnemar": p}


def summarize(results: Sequence[EpisodeResult], task: str) -> dict[str, Any]:
    """Aggregate episode results into a JSON-able summary with a printable `table`."""
    n = len(results)
    wins = sum(r.success for r in results)
    lo, hi = wilson_interval(wins, n)
    stages = results[0].stages if results else ()
    per_stage = []
    for i, name in enumerate(stages):
        # Each stage from its own condition: a block knocked upward counts as lifted even if the plate,
        # an earlier stage, never moved.
        k = sum(r.reached(i) for r in results)
        s_lo, s_hi = wilson_interval(k, n)
        per_stage.append(
            {"stage": i + 1, "name": name, "reached": k, "rate": k / n if n else 0.0, "ci95": [s_lo, s_hi]}
        )
    failures = Counter(r.failure for r in results if r.failure is not None)
    summary = {
        "task": task,
        "episodes": n,
        "successes": wins,
        "success_rate": wins / n if n else 0.0,
        "ci95": [lo, hi],
        "per_stage": per_stage,
        "failures": dict(sorted(failures.items())),
        "mean_steps": sum(r.steps for r in results) / n if n else 0.0,
        "rate_limited_steps": sum(r.rate_limited_steps for r in results),
        "rate_limited_episodes": sum(r.rate_limited_steps > 0 for r in results),
        "mean_seconds": sum(r.seconds for r in results) / n if n else 0.0,
    }
    contact = summarize_contact(results)
    if contact is not None:
        summary["contact"] = contact
    summary["table"] = format_table(summary)
    return summary


def summarize_contact(results: Sequence[EpisodeResult]) -> dict[str, Any] | None:
    """How the hands met things: medians over the episodes of the first touch's palm speed and force, and of
    each episode's peak pad force (largest over both hands). None when the simulator reported neither."""
    if not any(r.peak_pad_force for r in results):
        return None
    touched = [r.first_touch for r in results if r.first_touch is not None]
    peaks = [max(r.peak_pad_force.values()) for r in results if r.peak_pad_force]

    def median(values: list[float]) -> float | None:
        return float(statistics.median(values)) if values else None

    return {
        "touched_episodes": len(touched),
        "first_touch_speed_median": median([t["speed"] for t in touched]),
        "first_touch_force_median": median([t["force"] for t in touched]),
        "peak_pad_force_median": median(peaks),
        "peak_pad_force_max": max(peaks) if peaks else None,
    }


def format_table(summary: Mapping[str, Any]) -> str:
    """A Markdown table: overall success, each stage, and the failure kinds."""
    lo, hi = summary["ci95"]
    n = summary["episodes"]
    lines = [
        f"## {summary['task']}: {summary['successes']}/{n} successful episodes",
        "",
        "| measure | count | rate | Wilson 95% CI |",
        "|---|---|---|---|",
        f"| success | {summary['successes']}/{n} | {summary['success_rate']:.1%} | [{lo:.1%}, {hi:.1%}] |",
    ]
    for s in summary["per_stage"]:
        a, b = s["ci95"]
        lines.append(
            f"| stage {s['stage']} ({s['name']}) | {s['reached']}/{n} | {s['rate']:.1%} | [{a:.1%}, {b:.1%}] |"
        )
    for kind, count in summary["failures"].items():
        lines.append(f"| failure: {kind} | {count}/{n} | {count / n:.1%} | |")
    if "rate_limited_episodes" in summary:  # absent from summaries written before DECO-Sim limited speeds
        k = summary["rate_limited_episodes"]
        lines.append(
            f"| joint targets slowed to the servos' speed | {k}/{n} episodes, {summary['rate_limited_steps']} "
            f"steps | {k / n if n else 0:.1%} | |"
        )
    contact = summary.get("contact")
    if contact is not None:
        k = contact["touched_episodes"]
        touch = (
            f"median palm speed {contact['first_touch_speed_median']:.2f} mm/step, "
            f"pads read {contact['first_touch_force_median']:.2f} N"
            if k
            else ""
        )
        lines.append(f"| first touch (either hand) | {k}/{n} episodes | {touch} | |")
        if contact["peak_pad_force_median"] is not None:
            lines.append(
                f"| peak pad force (either hand) | median {contact['peak_pad_force_median']:.1f} N, "
                f"max {contact['peak_pad_force_max']:.1f} N | | |"
            )
    lines.append(
        f"\nmean episode length {summary['mean_steps']:.1f} steps, {summary['mean_seconds']:.2f} s wall time"
    )
    return "\n".join(lines)


def write_report(
    results: Sequence[EpisodeResult],
    out_dir: str | Path,
    *,
    task: str,
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Path]:
    """Write eval_info.json and summary.md into `out_dir`; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(results, task)
    info = {
        **dict(extra or {}),
        "summary": {k: v for k, v in summary.items() if k != "table"},
        "episodes": [r.to_json() for r in results],
    }
    paths = {"eval_info": out / "eval_info.json", "summary": out / "summary.md"}
    atomic.write_json(paths["eval_info"], info)
    atomic.write_text(paths["summary"], summary["table"] + "\n")
    return paths
