"""`deco bench learning`: demos -> every policy -> closed-loop success on every DECO-Sim task."""

from __future__ import annotations

import argparse

# Preset of each benchmark policy, per preset family. The plug-in policy starts from DECO's checkpoint.
FAMILIES: dict[str, dict[str, str]] = {
    "sim-small": {
        "DECO": "sim-small",
        "DECO.p": "sim-small-p",
        "DECO.p-blind": "sim-small-p-blind",
        "DECO.ds": "sim-small-ds",
        "DECO.cs": "sim-small-cs",
        "DP": "sim-small-dp",
        "DP.t": "sim-small-dp-t",
        "ACT": "sim-small-act",
    },
    # sim-small with the DECO policies predicting actions relative to the state; the baselines as in sim-small
    "sim-small-rel": {
        "DECO": "sim-small-rel",
        "DECO.p": "sim-small-rel-p",
        "DECO.p-blind": "sim-small-rel-p-blind",
        "DECO.ds": "sim-small-rel-ds",
        "DECO.cs": "sim-small-rel-cs",
        "DP": "sim-small-dp",
        "DP.t": "sim-small-dp-t",
        "ACT": "sim-small-act",
    },
    "paper": {
        "DECO": "deco",
        "DECO.p": "deco-p",
        "DECO.p-blind": "deco-p-blind",
        "DECO.ds": "deco-ds",
        "DECO.cs": "deco-cs",
        "DP": "dp",
        "DP.t": "dp-t",
        "ACT": "act",
    },
    "debug": {
        "DECO": "debug",
        "DECO.p": "debug-p",
        "DECO.p-blind": "debug-p-blind",
        "DECO.ds": "debug-ds",
        "DECO.cs": "debug-cs",
        "DP": "debug-dp",
        "DP.t": "debug-dp-t",
        "ACT": "debug-act",
    },
}


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    bench = subparsers.add_parser("bench", help="benchmarks through the package's own pipeline")
    verbs = bench.add_subparsers(dest="bench_verb", metavar="BENCH_VERB", required=True)
    p = verbs.add_parser(
        "learning",
        help="record demos of every DECO-Sim task, train DECO, DECO.p (and its touch-blind control), DECO.ds, "
        "DECO.cs, DP, DP.t and ACT, evaluate each on each task; resumable",
    )
    p.add_argument("--out", default="outputs/bench_learning", help="output folder (results.md inside)")
    p.add_argument(
        "--cells",
        nargs="+",
        default=None,
        help="run only these cells (glob patterns such as 'train:DECO*' or 'eval:*:lid_press'), "
        "with the cells they need; `--list` shows them",
    )
    p.add_argument("--list", action="store_true", help="print the recipe's cells and whether each is done")
    p.add_argument("--tasks", nargs="+", default=None, help="DECO-Sim tasks (default: all three)")
    p.add_argument(
        "--policies",
        nargs="+",
        default=None,
        help=f"subset of {list(FAMILIES['sim-small'])}; NAME@SEED adds a replicate of NAME trained with "
        "training seed SEED on the same base (e.g. DECO.p@1; the others train with seed 0)",
    )
    p.add_argument(
        "--family",
        choices=sorted(FAMILIES),
        default=None,
        help="preset family: sim-small on a CPU (default), sim-small-rel (its DECO policies predicting actions "
        "relative to the state), paper with --device cuda, debug for tests",
    )
    p.add_argument(
        "--touch-hidden",
        nargs="*",
        default=None,
        metavar="POLICY",
        help="tactile policies evaluated once more on the strongly tactile tasks with every taxel given to "
        "them as zero, rows 'POLICY, touch hidden' (default: DECO.p and its replicates; no names: none)",
    )
    p.add_argument("--device", choices=("cpu", "cuda"), default="cpu")
    p.add_argument("--demos", type=int, default=None, help="demonstrations per task (default 40)")
    p.add_argument(
        "--eval-episodes", type=int, default=None, help="episodes per policy and task (default 100)"
    )
    p.add_argument("--steps", type=int, default=None, help="training steps of every policy (plug-in: half)")
    p.add_argument(
        "--plugin-steps",
        type=int,
        default=None,
        metavar="N",
        help="training steps of the plug-in policies (DECO.p, its blind control and replicates), over --steps: "
        "a longer adapter on a base trained before, in the same folder under a new name (NAME@SEED)",
    )
    p.add_argument(
        "--image-size",
        type=int,
        nargs=2,
        default=None,
        metavar=("H", "W"),
        help="camera resolution for recording and evaluation (default 96 128)",
    )
    p.add_argument(
        "--n-action-steps",
        type=int,
        default=None,
        metavar="N",
        help="actions every policy executes from each predicted chunk before it samples the next (default 4; "
        "1 replans at every control step, so a policy can stop on what its pads felt one step earlier, "
        "at four times the sampling); a folder holds one recipe",
    )
    p.add_argument(
        "--contact-weight",
        type=float,
        default=None,
        metavar="W",
        help="every training draws the contact events (frames where the pads' summed reading changes by "
        "more than TrainConfig.contact_change, and the 2 frames either side) W times as often as the "
        "other frames (default 1: each frame once per epoch); a folder holds one recipe",
    )
    p.add_argument(
        "--action-noise",
        type=float,
        default=None,
        metavar="SIGMA",
        help="record the demonstrations with Gaussian noise of SIGMA rad on the executed arm joints, each "
        "draw held for --n-action-steps control steps, the frames keeping the expert's own actions (noise "
        "injection, as DART; default 0); a folder holds one recipe",
    )
    p.add_argument(
        "--takeover-from",
        default=None,
        metavar="FOLDER:POLICY",
        help="DAgger-style data: POLICY, trained in the benchmark folder FOLDER, drives episodes of every task "
        "until its pads first read a force; the expert takes over from there, and its successful takeovers "
        "join the demonstrations every policy here trains on (cells takeover:TASK; seeds from 400000); a "
        "folder holds one recipe",
    )
    p.add_argument(
        "--takeover-episodes",
        type=int,
        default=None,
        metavar="N",
        help="successful takeovers per task (default 40)",
    )
    p.add_argument(
        "--takeover-delay",
        type=int,
        default=None,
        metavar="N",
        help="the expert takes over a number of control steps after the pads' first reading drawn uniformly "
        "from 0 to N per episode (default 0: at the first reading)",
    )
    p.add_argument(
        "--eval-batch",
        type=int,
        default=None,
        help="episodes an evaluation runs side by side, the chunks that are due sampled in one forward "
        "(default 8; 1 runs them one at a time; the episodes, seeds and noise are the same)",
    )
    p.add_argument(
        "--clamp-state",
        action="store_true",
        help="evaluations clamp the observed state to the demonstrations' per-joint [min, max] before the "
        "network sees it (as deco eval --clamp-state): for tasks whose demonstrations barely move a joint",
    )
    p.add_argument(
        "--state-noise",
        type=float,
        default=None,
        metavar="STD",
        help="every DECO policy trains with Gaussian noise of STD (units of each joint's spread in the "
        "demonstrations) on its observed state (TrainConfig.state_noise; default 0); a folder holds one recipe",
    )
    p.add_argument(
        "--same-noise",
        action="store_true",
        help="evaluations restart the sampler's noise every episode, so every episode draws the same (as deco "
        "eval --same-noise; how every run until the logbook's section 30 evaluated); a folder holds one recipe",
    )
    p.set_defaults(func=_learning)


def make_recipe(args: argparse.Namespace):
    from dataclasses import replace

    from deco.bench.learning import CUDA_POLICIES, Recipe

    recipe = Recipe(device=args.device)
    family = args.family or ("paper" if args.device == "cuda" else "sim-small")
    policies = list(CUDA_POLICIES if family == "paper" else recipe.policies)
    policies = [replace(p, preset=FAMILIES[family][p.name]) for p in policies]
    if args.policies:
        policies = select_policies(policies, args.policies)
    if args.steps is not None:
        policies = [replace(p, steps=max(1, args.steps // 2) if p.base else args.steps) for p in policies]
    if args.plugin_steps is not None:
        if args.plugin_steps < 1:
            raise ValueError(f"--plugin-steps must be at least 1, got {args.plugin_steps}")
        policies = [replace(p, steps=args.plugin_steps) if p.base else p for p in policies]
    if args.touch_hidden is None:  # what the adapter's gain rests on: touch read at run time, or not
        hidden = [p.name for p in policies if p.name.partition("@")[0] == "DECO.p"]
    else:  # the Recipe checks them
        hidden = list(dict.fromkeys(args.touch_hidden))
    changes = {"policies": tuple(policies), "touch_hidden": tuple(hidden)}
    if args.tasks:
        changes["tasks"] = tuple(args.tasks)
    keys = ("demos", "eval_episodes", "n_action_steps", "contact_weight", "action_noise", "takeover_from")
    keys += ("state_noise",)
    for key in (*keys, "takeover_episodes", "takeover_delay"):
        if getattr(args, key) is not None:
            changes[key] = getattr(args, key)
    if args.image_size:
        changes["image_size"] = tuple(args.image_size)
    if args.clamp_state:
        changes["clamp_state"] = True
    if args.same_noise:
        changes["episode_noise"] = False
    return replace(recipe, **changes)


def select_policies(policies: list, names: list[str]) -> list:
    """The specs `names` asks for, in the recipe's order: NAME, or NAME@SEED for a replicate of NAME with
    training seed SEED (named so, on NAME's base), listed after NAME's other seeds."""
    from dataclasses import replace

    order = {p.name: i for i, p in enumerate(policies)}
    chosen = {}
    for name in names:
        base_name, at, seed = name.partition("@")
        if base_name not in order:
            raise ValueError(f"unknown policy {name!r}; choose from {list(order)} (or NAME@SEED)")
        spec = policies[order[base_name]]
        if at and not seed.isdigit():
            raise ValueError(f"{name!r}: a replicate is NAME@SEED with SEED a non-negative integer")
        if at and int(seed) == spec.seed:
            raise ValueError(f"{name!r} is {base_name} itself, which trains with seed {spec.seed}")
        chosen[name] = replace(spec, name=name, seed=int(seed)) if at else spec
    return sorted(chosen.values(), key=lambda p: (order[p.name.partition("@")[0]], p.seed))


def _learning(args: argparse.Namespace) -> int:
    from deco.bench.learning import EVAL_BATCH, Interrupted, LearningBenchmark, select_cells
    from deco.sim.tasks import get_task

    recipe = make_recipe(args)
    for t in recipe.tasks:
        get_task(t)  # a typo is an error now, not after an hour of training
    if args.eval_batch is not None and args.eval_batch < 1:
        raise SystemExit(f"deco bench learning: --eval-batch must be at least 1, got {args.eval_batch}")
    bench = LearningBenchmark(args.out, recipe, eval_batch=args.eval_batch or EVAL_BATCH)
    if args.list:
        for cell in select_cells(recipe, args.cells):
            print(f"{'done' if bench.result(cell) else 'todo'}  {cell}")
        return 0
    try:
        results = bench.run(args.cells)
    except Interrupted as e:
        print(f"deco bench learning: stopped: {e}. Run the same command again to resume.")
        return 130
    from deco.bench.learning import results_table

    print(results_table(results))
    print(f"results: {bench.out / 'results.md'}, {bench.out / 'results.json'}, {bench.out / 'results.png'}")
    return 0
