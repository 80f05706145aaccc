"""`deco quickstart`: from nothing to trained, evaluated DECO and DECO.p policies on this machine.

It is the learning benchmark's first two rows (`deco.bench.learning`): it records scripted demonstrations
of the DECO-Sim tasks (two strongly tactile ones and the weakly tactile control) into one multi-task
dataset, trains a vision DECO, freezes it and trains the plug-in tactile adapter on cached image tokens,
evaluates both closed-loop on unseen seeds and writes `report.md` with the tables, loss curves and
rollout videos. Interrupted (Ctrl-C), it stops as a whole, keeps every finished step and the training's
last checkpoint, and the same command resumes.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import time
from dataclasses import replace
from pathlib import Path

from deco.bench.learning import TASKS, Recipe

# The benchmark's own DECO and DECO.p cells, so a quickstart run is a part of `deco bench learning`.
# DECO.p is evaluated once more with its taxels hidden on the strongly tactile tasks: whether its gain is touch.
QUICK = Recipe(
    tasks=TASKS,
    policies=tuple(p for p in Recipe().policies if p.name in ("DECO", "DECO.p")),
    touch_hidden=("DECO.p",),
)


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "quickstart",
        help="record DECO-Sim demos, train vision DECO and the tactile adapter, evaluate both, write a report",
    )
    p.add_argument("--out", default="outputs/quickstart", help="output folder (report.md inside)")
    p.add_argument("--tasks", nargs="+", default=None, help=f"DECO-Sim tasks (default {list(QUICK.tasks)})")
    p.add_argument(
        "--preset", default="sim-small", help="vision preset; its plug-in counterpart is found by name"
    )
    p.add_argument("--demos", type=int, help=f"demonstrations per task (default {QUICK.demos})")
    p.add_argument("--vision-steps", type=int, help=f"vision-stage steps (default {QUICK.policies[0].steps})")
    p.add_argument(
        "--plugin-steps", type=int, help=f"plug-in-stage steps (default {QUICK.policies[1].steps})"
    )
    p.add_argument(
        "--eval-episodes", type=int, help=f"episodes per policy and task (default {QUICK.eval_episodes})"
    )
    p.add_argument(
        "--image-size", type=int, nargs=2, metavar=("H", "W"), help="camera resolution (default 96 128)"
    )
    p.add_argument("--overwrite", action="store_true", help="start afresh instead of resuming in --out")
    p.set_defaults(func=_quickstart)


def plugin_preset_for(vision: str) -> str:
    from deco.config import PRESETS, get_preset

    get_preset(vision)
    for p in PRESETS.values():
        if p.base == vision and p.train.stage == "plugin":
            return p.name
    raise ValueError(f"no plug-in preset has {vision!r} as its base; choose e.g. sim-small, debug or deco")


def measure_latency(checkpoint: str, adapter: str | None, task: str, repeats: int = 10) -> dict[str, float]:
    """Median and p90 milliseconds per action chunk on a real simulator observation."""
    from deco.runtime import PolicyRuntime
    from deco.sim.env import DecoSimEnv

    policy = PolicyRuntime.from_checkpoint(checkpoint, adapter=adapter, device="cpu", seed=0)
    with DecoSimEnv(task) as env:
        obs, _ = env.reset(seed=0)
    obs = {k: v for k, v in obs.items() if k in policy.features}
    times = []
    for i in range(repeats + 2):
        t0 = time.perf_counter()
        policy.predict_action_chunk(obs)
        if i >= 2:
            times.append(1e3 * (time.perf_counter() - t0))
    times.sort()
    return {"median_ms": statistics.median(times), "p90_ms": times[int(0.9 * (len(times) - 1))]}


def quickstart(out: Path, recipe: Recipe) -> Path:
    from deco.bench.learning import LearningBenchmark, results_table

    t0 = time.time()
    bench = LearningBenchmark(out, recipe)
    results = bench.run()
    report = write_report(bench, results)
    print("\n" + results_table(results))
    print(phase_table(bench))
    print(f"report: {report} ({(time.time() - t0) / 60:.1f} min this run)")
    return report


def phase_table(bench) -> str:
    from deco.bench.learning import cell_names

    lines = ["| step | wall time | CPU time |", "|---|---:|---:|"]
    total = 0.0
    for cell in cell_names(bench.recipe):
        r = bench.result(cell)
        if r is not None:
            total += r["wall_s"]
            lines.append(f"| {cell} | {r['wall_s'] / 60:.1f} min | {r['cpu_s'] / 60:.1f} min |")
    lines.append(f"| total | {total / 60:.1f} min | |")
    return "\n".join(lines) + "\n"


def write_report(bench, results: dict) -> Path:
    from deco.bench.learning import results_table
    from deco.train.logger import plot_loss_curve

    out, recipe = bench.out, bench.recipe
    base, plug = recipe.policies
    trained = {p.name: bench.result(f"train:{p.name}") for p in recipe.policies}
    latency = {
        base.name: measure_latency(trained[base.name]["checkpoint"], None, recipe.tasks[0]),
        plug.name: measure_latency(
            trained[plug.name]["base_checkpoint"], trained[plug.name]["adapter"], recipe.tasks[0]
        ),
    }
    for p in recipe.policies:
        plot_loss_curve(bench.run_dir(p.name) / "metrics.jsonl", out / f"loss_{p.name}.png")
    m = results["machine"]
    lines = [
        "# DECO quickstart",
        "",
        f"{m['date']}, {m['processor']}, {m['threads']} CPU threads, torch {m['torch']}. {recipe.demos} "
        f"demonstrations per task, one multi-task dataset; {base.name} (`{base.preset}`) {base.steps} steps, "
        f"then {plug.name} (`{plug.preset}`, the tactile adapter on the frozen {base.name}) {plug.steps} steps; "
        f"{recipe.eval_episodes} evaluation episodes per policy and task on seeds unseen in the demonstrations.",
        "",
        "## Closed-loop success",
        "",
        results_table(results),
        f'Rows "{plug.name}, touch hidden": the same {plug.name} given every taxel as zero at run time, on the '
        "strongly tactile tasks. Where it does as well as with touch, its gain over "
        f"{base.name} is not touch read at run time.",
        "",
        "## Inference latency (one action chunk, this CPU)",
        "",
        "| policy | median | p90 |",
        "|---|---:|---:|",
        *(f"| {k} | {v['median_ms']:.1f} ms | {v['p90_ms']:.1f} ms |" for k, v in latency.items()),
        "",
        "## Loss curves",
        "",
        *(f"![{p.name}](loss_{p.name}.png)" for p in recipe.policies),
        "",
        "## Rollouts",
        "",
    ]
    for p in recipe.policies:
        for t in recipe.tasks:
            for video in sorted((bench.eval_dir(p.name, t) / "videos").glob("*.mp4")):
                lines.append(f"- {p.name} on `{t}`: [{video.name}]({video.relative_to(out)})")
    lines += ["", "## Time", "", phase_table(bench)]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    (out / "report.json").write_text(json.dumps({**results, "latency": latency}, indent=2))
    return path


def _quickstart(args: argparse.Namespace) -> int:
    from deco.bench.learning import Interrupted

    out = Path(args.out)
    if args.overwrite and out.exists():
        shutil.rmtree(out)
    plugin = plugin_preset_for(args.preset)
    base, plug = QUICK.policies
    base = replace(base, preset=args.preset, steps=args.vision_steps or base.steps)
    plug = replace(plug, preset=plugin, steps=args.plugin_steps or plug.steps)
    changes: dict = {"policies": (base, plug)}
    if args.tasks:
        bad = sorted(set(args.tasks) - set(TASKS))
        if bad:
            raise ValueError(f"unknown tasks {bad}; choose from {list(TASKS)}")
        changes["tasks"] = tuple(args.tasks)
    if args.demos:
        changes["demos"] = args.demos
    if args.eval_episodes:
        changes["eval_episodes"] = args.eval_episodes
    if args.image_size:
        changes["image_size"] = tuple(args.image_size)
    try:
        quickstart(out, replace(QUICK, **changes))
    except (Interrupted, KeyboardInterrupt) as e:
        print(
            f"\ndeco quickstart: stopped ({e or 'interrupted'}). Finished steps are kept in {out} "
            "(and an interrupted training's last checkpoint); run the same command to resume, "
            "or add --overwrite to start afresh."
        )
        return 130
    return 0
