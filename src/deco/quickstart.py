"""`deco quickstart`: from nothing to a trained, evaluated DECO policy on this machine.

Records scripted demonstrations in DECO-Sim, trains a vision DECO, freezes it and trains the plug-in
tactile adapter, evaluates both closed-loop and writes `report.md` with the PNGs and MP4s it links.
The default fits a 2-core CPU in about half an hour (preset `sim-small`: ResNet-18 trunk on two
96x128 views, 4 blocks of width 256); `--full` runs a longer recipe; `--preset deco` and friends
are one flag away.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Recipe:
    demos: int  # expert demonstrations recorded
    vision_steps: int  # optimiser steps of the vision stage
    plugin_steps: int  # optimiser steps of the plug-in stage
    eval_episodes: int  # closed-loop episodes per policy
    n_videos: int = 2  # rollout videos per policy


DEFAULT = Recipe(demos=40, vision_steps=1000, plugin_steps=500, eval_episodes=20)
FULL = Recipe(demos=100, vision_steps=3000, plugin_steps=1500, eval_episodes=50, n_videos=3)


def add_commands(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "quickstart",
        help="record demos in DECO-Sim, train vision DECO and the tactile adapter, evaluate both, write a report",
    )
    p.add_argument("--out", default="outputs/quickstart", help="output folder (report.md inside)")
    p.add_argument(
        "--task", default="lid_press", help="DECO-Sim task: lid_press (strongly tactile) or pick_place"
    )
    p.add_argument("--full", action="store_true", help="the longer recipe (more demos, steps and episodes)")
    p.add_argument(
        "--preset", default="sim-small", help="vision preset; its plug-in counterpart is found by name"
    )
    p.add_argument("--demos", type=int, help="override: demonstrations")
    p.add_argument("--vision-steps", type=int, help="override: vision-stage steps")
    p.add_argument("--plugin-steps", type=int, help="override: plug-in-stage steps")
    p.add_argument("--eval-episodes", type=int, help="override: evaluation episodes per policy")
    p.add_argument("--n-videos", type=int, help="override: rollout videos per policy")
    p.add_argument("--seed", type=int, default=0, help="demos use seeds seed.., evaluation seed+1000..")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    p.set_defaults(func=_quickstart)


def plugin_preset_for(vision: str) -> str:
    from deco.config import PRESETS, get_preset

    get_preset(vision)
    for p in PRESETS.values():
        if p.base == vision and p.train.stage == "plugin":
            return p.name
    raise ValueError(f"no plug-in preset has {vision!r} as its base; choose e.g. sim-small, debug or deco")


def _phase(name: str) -> None:
    print(f"\n== {name} ==", flush=True)


def measure_latency(checkpoint: Path, adapter: Path | None, task: str, repeats: int = 10) -> dict[str, float]:
    """Median and p90 milliseconds per action chunk on a real simulator observation."""
    from deco.policy import Policy
    from deco.sim.env import DecoSimEnv

    policy = Policy.from_checkpoint(checkpoint, adapter=adapter, device="cpu", seed=0)
    env = DecoSimEnv(task)
    obs, _ = env.reset(seed=0)
    obs = {k: v for k, v in obs.items() if k in policy.features}
    env.close()
    times = []
    for i in range(repeats + 2):
        t0 = time.perf_counter()
        policy.predict_action_chunk(obs)
        if i >= 2:
            times.append(1e3 * (time.perf_counter() - t0))
    times.sort()
    return {"median_ms": statistics.median(times), "p90_ms": times[int(0.9 * (len(times) - 1))]}


def evaluate(checkpoint: Path, adapter: Path | None, task: str, recipe: Recipe, seed: int, out: Path) -> dict:
    import functools

    from deco.eval.commands import checkpoint_policy
    from deco.eval.report import summarize, write_report
    from deco.eval.rollout import run_episodes

    factory = functools.partial(checkpoint_policy, str(checkpoint), str(adapter) if adapter else None, 2)
    results = run_episodes(
        factory, task, recipe.eval_episodes, seed, video_dir=out / "videos", n_videos=recipe.n_videos
    )
    write_report(results, out, task=task, extra={"checkpoint": str(checkpoint), "adapter": str(adapter)})
    return summarize(results, task)


def quickstart(out: Path, task: str, recipe: Recipe, preset: str = "sim-small", seed: int = 0) -> Path:
    from deco.config import get_preset
    from deco.model.commands import preset_info
    from deco.sim.record import record_demos
    from deco.train.trainer import RunSpec, latest_checkpoint, train

    plugin = plugin_preset_for(preset)
    t_start = time.time()
    timings: dict[str, float] = {}

    def timed(name: str, fn, *a, **kw):
        _phase(name)
        t0 = time.time()
        value = fn(*a, **kw)
        timings[name] = time.time() - t0
        return value

    demos = out / "demos"
    timed(
        f"1/5 recording {recipe.demos} {task} demonstrations",
        record_demos,
        task,
        recipe.demos,
        demos,
        seed=seed,
        overwrite=True,
    )

    def stage(name: str, steps: int, init_from: Path | None, run: Path) -> Path:
        p = get_preset(name)
        cfg = replace(p.train, val_every=max(steps // 4, 1), save_every=max(steps // 2, 1))
        spec = RunSpec(
            preset=p.name,
            model=p.model,
            train=cfg,
            data=str(demos),
            out=run,
            steps=steps,
            init_from=str(init_from) if init_from else None,
        )
        train(spec)
        return latest_checkpoint(run)

    vision_ckpt = timed(
        f"2/5 training vision DECO ({preset}, {recipe.vision_steps} steps)",
        stage,
        preset,
        recipe.vision_steps,
        None,
        out / "vision",
    )
    plugin_ckpt = timed(
        f"3/5 training the tactile adapter ({plugin}, {recipe.plugin_steps} steps)",
        stage,
        plugin,
        recipe.plugin_steps,
        vision_ckpt,
        out / "plugin",
    )
    adapter = out / "plugin" / "adapter"
    ev = {}
    ev["vision"] = timed(
        "4/5 evaluating vision DECO",
        evaluate,
        vision_ckpt,
        None,
        task,
        recipe,
        seed + 1000,
        out / "eval_vision",
    )
    ev["plugin"] = timed(
        "4/5 evaluating DECO.p (vision + tactile adapter)",
        evaluate,
        vision_ckpt,
        adapter,
        task,
        recipe,
        seed + 1000,
        out / "eval_plugin",
    )
    _phase("5/5 report")
    latency = {
        "vision": measure_latency(vision_ckpt, None, task),
        "plugin": measure_latency(vision_ckpt, adapter, task),
    }
    info = {"vision": preset_info(preset), "plugin": preset_info(plugin)}
    timings["total"] = time.time() - t_start
    report = write_quickstart_report(
        out,
        task=task,
        recipe=recipe,
        evals=ev,
        latency=latency,
        info=info,
        timings=timings,
        plugin_ckpt=plugin_ckpt,
    )
    print(f"\nreport: {report} ({timings['total'] / 60:.1f} min)")
    return report


def _pct(x: float) -> str:
    return f"{100 * x:.0f}%"


def write_quickstart_report(
    out: Path,
    *,
    task: str,
    recipe: Recipe,
    evals: dict,
    latency: dict,
    info: dict,
    timings: dict,
    plugin_ckpt: Path | None,
) -> Path:
    import platform

    import torch

    from deco.train.logger import plot_loss_curve

    for run in ("vision", "plugin"):
        plot_loss_curve(out / run / "metrics.jsonl", out / f"loss_{run}.png")
    names = {"vision": f"DECO ({info['vision']['preset']})", "plugin": f"DECO.p ({info['plugin']['preset']})"}
    lines = [
        f"# DECO quickstart: `{task}`",
        "",
        f"{time.strftime('%Y-%m-%d %H:%M')}, {platform.processor() or platform.machine()}, "
        f"{torch.get_num_threads()} CPU threads, torch {torch.__version__}. "
        f"{recipe.demos} demonstrations, {recipe.vision_steps} vision steps, {recipe.plugin_steps} adapter "
        f"steps, {recipe.eval_episodes} evaluation episodes per policy (seeds unseen in the demos).",
        "",
        "## Closed-loop success",
        "",
    ]
    stages = [s["name"] for s in next(iter(evals.values()))["per_stage"]]
    lines.append(
        "| policy | success | Wilson 95% | "
        + " | ".join(f"stage {i + 1}: {n}" for i, n in enumerate(stages))
        + " | failures |"
    )
    lines.append("|---|---|---|" + "---|" * len(stages) + "---|")
    for key, s in evals.items():
        lo, hi = s["ci95"]
        per = " | ".join(f"{p['reached']}/{s['episodes']}" for p in s["per_stage"])
        fails = ", ".join(f"{k} {v}" for k, v in s["failures"].items()) or "none"
        lines.append(
            f"| {names[key]} | {s['successes']}/{s['episodes']} ({_pct(s['success_rate'])}) | "
            f"[{_pct(lo)}, {_pct(hi)}] | {per} | {fails} |"
        )
    lines += ["", "## Parameters", "", "| stage | preset | total | trainable |", "|---|---|---:|---:|"]
    for key in ("vision", "plugin"):
        i = info[key]
        lines.append(f"| {key} | `{i['preset']}` | {i['total_params']:,} | {i['trainable_params']:,} |")
    lines += [
        "",
        "## Inference latency (one action chunk, this CPU)",
        "",
        "| policy | median | p90 |",
        "|---|---:|---:|",
    ]
    for key, lat in latency.items():
        lines.append(f"| {names[key]} | {lat['median_ms']:.1f} ms | {lat['p90_ms']:.1f} ms |")
    lines += [
        "",
        "## Loss curves",
        "",
        "![vision](loss_vision.png) ![plugin](loss_plugin.png)",
        "",
        "## Rollouts",
        "",
    ]
    for key in evals:
        for video in sorted((out / f"eval_{key}" / "videos").glob("*.mp4")):
            lines.append(f"- {names[key]}: [{video.name}]({video.relative_to(out)})")
    lines += ["", "## Wall time", "", "| phase | seconds |", "|---|---:|"]
    lines += [f"| {k} | {v:.0f} |" for k, v in timings.items()]
    lines += [
        "",
        "Checkpoints: `vision/`, `plugin/` (adapter in `plugin/adapter/`). Raw results: "
        "`eval_*/eval_info.json`.",
        "",
    ]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    (out / "report.json").write_text(
        json.dumps(
            {
                "task": task,
                "recipe": recipe.__dict__,
                "evals": {k: {x: y for x, y in v.items() if x != "table"} for k, v in evals.items()},
                "latency": latency,
                "timings": timings,
                "params": {
                    k: {"total": v["total_params"], "trainable": v["trainable_params"]}
                    for k, v in info.items()
                },
            },
            indent=2,
        )
    )
    return path


def _quickstart(args: argparse.Namespace) -> int:
    out = Path(args.out)
    if out.exists() and any(out.iterdir()):
        if not args.overwrite:
            raise ValueError(f"{out} exists and is not empty; pass --overwrite or another --out")
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    base = FULL if args.full else DEFAULT
    changes: dict[str, Any] = {
        k: getattr(args, k)
        for k in ("demos", "vision_steps", "plugin_steps", "eval_episodes", "n_videos")
        if getattr(args, k) is not None
    }
    quickstart(out, args.task, replace(base, **changes), preset=args.preset, seed=args.seed)
    return 0
