"""The learning benchmark: what touch buys, measured end to end in DECO-Sim.

For every task it records expert demonstrations into one multi-task dataset (the task index is each
policy's task condition, as the paper trains per scenario), trains each policy of the recipe on it
(DECO vision; DECO.p on that frozen base, and its touch-blind control DECO.p-blind; DECO.ds and DECO.cs
from scratch; the DP, DP.t and ACT baselines), evaluates every policy on every task on unseen seeds (and the adapter once more on the strongly tactile
tasks with every taxel hidden from it, the control that says whether its gain is touch read at run time)
and writes `results.json`,
`results.md` (success, Wilson 95% interval, per-stage counts, trainable parameters, CPU time) and
`results.png`.

With `Recipe.takeover_from` a policy trained in another benchmark folder drives episodes of every task until
its pads first read a force, the expert takes over, and those frames join the demonstrations (cells
`takeover:TASK`; DAgger-style data, `deco.sim.record.record_takeovers`).

Every cell (one recording, one training, one evaluation) writes its result file when it completes and is
skipped when that file exists, so an interrupted run resumes where it stopped (an interrupted training
continues from its last checkpoint); `--cells` runs a subset. Evaluation seeds start at EVAL_SEED, far
from the demonstration seeds (0, 1, ... per task) and below the blind sweeps' seeds.
"""

from __future__ import annotations

import functools
import json
import math
import os
import platform
import shutil
import time
import warnings
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from deco import atomic

EVAL_SEED = 100_000
# Seeds of the takeover recordings (`Recipe.takeover_from`): apart from the demonstrations' (0, 1, ...), the
# evaluation's and the tuning (200,000+) and budget (300,000+) seeds the README's diagnostics use.
TAKEOVER_SEED = 400_000
# Episodes an evaluation cell runs side by side (deco.eval.rollout's batch_size): how it computes, not what
# it measures, so it is not part of the recipe; each cell records its own.
EVAL_BATCH = 8
# How a folder written before a recipe field existed ran, where that was not the field's default.
BEFORE_FIELD = {"episode_noise": False}
TASKS = ("pick_place", "lid_press", "plug_insert")


@dataclass(frozen=True)
class PolicySpec:
    name: str  # row label (DECO, DECO.p, ...)
    preset: str  # deco.config preset
    steps: int  # optimiser steps
    base: str | None = None  # the policy whose final checkpoint this one starts from (plug-in stage)
    # training seed (TrainConfig.seed: initialisation, data order, flow noise and validation split); a
    # replicate is the same spec under another name and seed, on the same base
    seed: int = 0


@dataclass(frozen=True)
class Recipe:
    tasks: tuple[str, ...] = TASKS
    demos: int = 40  # expert demonstrations per task
    image_size: tuple[int, int] = (96, 128)  # camera resolution for recording and evaluation
    eval_episodes: int = 100  # per policy and task
    # actions executed per predicted chunk, the same for every policy: few enough that a policy feels the
    # plug seat and stops within the steps its sprung seat leaves before the pins break
    n_action_steps: int = 4
    policies: tuple[PolicySpec, ...] = field(
        default_factory=lambda: (
            PolicySpec("DECO", "sim-small", 2000),
            PolicySpec("DECO.p", "sim-small-p", 2000, base="DECO"),
            # the touch-blind control: DECO.p's adapter, parameters and steps with the pads read as zero
            PolicySpec("DECO.p-blind", "sim-small-p-blind", 2000, base="DECO"),
            PolicySpec("DECO.ds", "sim-small-ds", 2000),
            PolicySpec("DECO.cs", "sim-small-cs", 2000),
            PolicySpec("DP", "sim-small-dp", 2000),
            PolicySpec("DP.t", "sim-small-dp-t", 2000),
            PolicySpec("ACT", "sim-small-act", 2000),
        )
    )
    device: str = "cpu"
    # Tactile policies evaluated a second time on the strongly tactile tasks with every taxel given to them
    # as zero (the simulator's pads still read as usual): a gain over the vision policy that survives this
    # is not touch read at run time. Rows "NAME, touch hidden"; cells eval-hidden:NAME:TASK.
    touch_hidden: tuple[str, ...] = ()
    # Every training draws the frames at or near a contact event this many times as often as the others
    # (TrainConfig.contact_weight; its change and margin at their defaults); 1 = each frame once per epoch.
    contact_weight: float = 1.0
    # TrainConfig.state_noise of every DECO policy's training (std in units of each joint's spread); 0 = off
    state_noise: float = 0.0
    # The demonstrations' executed arm joints perturbed by Gaussian noise of this standard deviation (rad),
    # each draw held for n_action_steps control steps, the frames keeping the expert's own actions
    # (deco.sim.record, noise injection as DART); 0 = the expert's own path.
    action_noise: float = 0.0
    # DAgger-style data (deco.sim.record.record_takeovers): "FOLDER:POLICY" names a policy trained in another
    # benchmark folder; for every task it drives `takeover_episodes` episodes from TAKEOVER_SEED on until
    # its pads first read a force, the expert takes over from there, and the successful takeovers (the
    # expert's frames only) join the demonstrations every policy here trains on. None: demonstrations only.
    takeover_from: str | None = None
    takeover_episodes: int = 40
    # the takeover comes a number of control steps after the pads' first reading drawn uniformly from 0 to
    # this per episode: 0 takes over at the first touch, more lets the policy's own pushes, lift-offs and
    # returns come first
    takeover_delay: int = 0
    # Evaluations clamp the observed state to the demonstrations' per-joint [min, max] before the network
    # sees it (PolicyRuntime's clamp_state). Where a joint barely moved in the demonstrations (fingers kept
    # flat: a std of 1e-4 rad) a policy's contact that bends it 0.01 rad reaches the network 100 stds out;
    # clamped, it reads as the most the demonstrations showed. False: the state as observed.
    clamp_state: bool = False
    # Each evaluation episode samples with noise of its own (deco.eval.rollout's episode_noise), the same for
    # every policy on that episode. False restarts one stream every episode, as every run until the
    # logbook's section 30 did (a folder written before this field holds such a run).
    episode_noise: bool = True

    def __post_init__(self) -> None:
        from deco.config import get_preset

        names = [p.name for p in self.policies]
        if len(set(names)) != len(names):
            raise ValueError(f"policy names must be unique, got {names}")
        unknown = [n for n in self.touch_hidden if n not in names]
        if unknown:
            raise ValueError(f"touch_hidden names {unknown}, not among the recipe's policies {names}")
        if self.touch_hidden:
            models = {
                p.name: get_preset(p.preset).model for p in self.policies if p.name in self.touch_hidden
            }
            blind = [n for n, m in models.items() if m.tactile == "none" or m.tactile_scale == "zero"]
            if blind:
                raise ValueError(
                    f"touch_hidden {blind}: these policies read no touch, there is nothing to hide"
                )
        for p in self.policies:
            if p.base is not None and p.base not in names:
                raise ValueError(f"{p.name} starts from {p.base!r}, which is not in the recipe: {names}")
        if not (math.isfinite(self.contact_weight) and self.contact_weight > 0):
            raise ValueError(f"contact_weight must be positive, got {self.contact_weight}")
        if not (math.isfinite(self.state_noise) and self.state_noise >= 0):
            raise ValueError(f"state_noise must be non-negative, got {self.state_noise}")
        if self.demos < 1 or self.eval_episodes < 1:
            raise ValueError(f"demos and eval_episodes must be >= 1, got {self.demos}, {self.eval_episodes}")
        chunks = {p.name: get_preset(p.preset).model.chunk_size for p in self.policies}
        if not 1 <= self.n_action_steps <= min(chunks.values(), default=self.n_action_steps):
            raise ValueError(
                f"n_action_steps must be between 1 and the shortest chunk a policy predicts; got "
                f"{self.n_action_steps} with chunks {chunks}"
            )
        from deco.sim.record import check_noise

        check_noise(self.action_noise, noise_hold=self.n_action_steps)  # each draw held for a chunk's actions
        if self.takeover_from is not None:
            from deco.sim.experts import EXPERTS

            folder, _, policy = self.takeover_from.rpartition(":")
            if not folder or not policy:
                raise ValueError(f"takeover_from is FOLDER:POLICY, got {self.takeover_from!r}")
            if self.takeover_episodes < 1 or self.takeover_delay < 0:
                raise ValueError(
                    f"takeover_episodes must be >= 1 and takeover_delay >= 0, got {self.takeover_episodes} "
                    f"and {self.takeover_delay}"
                )
            cannot = [t for t in self.tasks if not EXPERTS[t].can_take_over()]
            if cannot:
                raise ValueError(
                    f"takeover_from: the experts of {cannot} have no resume script, so they cannot take over "
                    f"from a policy; those that can: {sorted(t for t, e in EXPERTS.items() if e.can_take_over())}"
                )
        # the baselines' configs have no action_frame: they predict absolute targets
        relative = [
            p.name
            for p in self.policies
            if getattr(get_preset(p.preset).model, "action_frame", None) == "state"
        ]
        if self.n_action_steps == 1 and relative:
            # Measured on plug_insert (results/learning-replan): 24 of 24 episodes of each relative policy
            # ended in the runtime's state range check, as each chunk's first-action error adds to the state.
            warnings.warn(
                f"n_action_steps=1 with policies that predict actions relative to the state ({relative}): "
                "every new chunk adds its first action's error to the state, and on plug_insert every "
                "episode drifted into the state range check; use absolute actions or more steps per chunk",
                stacklevel=2,
            )


# Paper-sized policies for a GPU run (`--device cuda`): the DECO-50 family and the original baselines.
CUDA_POLICIES = (
    PolicySpec("DECO", "deco", 20000),
    PolicySpec("DECO.p", "deco-p", 10000, base="DECO"),
    PolicySpec("DECO.p-blind", "deco-p-blind", 10000, base="DECO"),
    PolicySpec("DECO.ds", "deco-ds", 20000),
    PolicySpec("DECO.cs", "deco-cs", 20000),
    PolicySpec("DP", "dp", 20000),
    PolicySpec("DP.t", "dp-t", 20000),
    PolicySpec("ACT", "act", 20000),
)


class Interrupted(RuntimeError):
    """A training cell was stopped by SIGINT/SIGTERM: its checkpoint is kept, the benchmark stops."""


HIDDEN = "touch hidden"  # the row label's suffix of an evaluation with the taxels hidden from the policy


def hidden_evals(recipe: Recipe) -> list[tuple[str, str]]:
    """(policy, task) of every evaluation with the touch hidden: the recipe's `touch_hidden` policies on its
    strongly tactile tasks (`Task.touch == "strong"`)."""
    if not recipe.touch_hidden:
        return []
    from deco.sim.tasks import get_task

    strong = [t for t in recipe.tasks if get_task(t).touch == "strong"]
    return [(n, t) for n in recipe.touch_hidden for t in strong]


def cell_names(recipe: Recipe) -> list[str]:
    """Every cell of the recipe, in the order they run."""
    cells = [f"record:{t}" for t in recipe.tasks]
    if recipe.takeover_from is not None:
        cells += [f"takeover:{t}" for t in recipe.tasks]
    cells += [f"train:{p.name}" for p in recipe.policies]
    cells += [f"eval:{p.name}:{t}" for p in recipe.policies for t in recipe.tasks]
    cells += [f"eval-hidden:{n}:{t}" for n, t in hidden_evals(recipe)]
    return cells


def select_cells(recipe: Recipe, patterns: list[str] | None) -> list[str]:
    """The cells matching any of `patterns` (fnmatch, e.g. 'train:DECO*' or 'eval:*:lid_press'), plus
    the cells they need (a policy's training needs the recordings and its base)."""
    import fnmatch

    every = cell_names(recipe)
    if not patterns:
        return every
    chosen = {c for c in every if any(fnmatch.fnmatchcase(c, p) for p in patterns)}
    unknown = [p for p in patterns if not any(fnmatch.fnmatchcase(c, p) for c in every)]
    if unknown:
        raise ValueError(f"--cells {unknown} match no cell; cells are: {', '.join(every)}")
    specs = {p.name: p for p in recipe.policies}
    grew = True
    while grew:
        need = set()
        for c in chosen:
            kind, *rest = c.split(":")
            if kind in ("eval", "eval-hidden"):
                need.add(f"train:{rest[0]}")
            if kind == "train":
                need.update(f"record:{t}" for t in recipe.tasks)
                if recipe.takeover_from is not None:
                    need.update(f"takeover:{t}" for t in recipe.tasks)
                if specs[rest[0]].base:
                    need.add(f"train:{specs[rest[0]].base}")
        grew = not need <= chosen
        chosen |= need
    return [c for c in every if c in chosen]


class LearningBenchmark:
    def __init__(self, out: str | Path, recipe: Recipe, log=print, eval_batch: int = EVAL_BATCH) -> None:
        if eval_batch < 1:
            raise ValueError(f"eval_batch must be at least 1, got {eval_batch}")
        self.out = Path(out)
        self.recipe = recipe
        self.eval_batch = eval_batch
        self.log = log
        self.specs = {p.name: p for p in recipe.policies}

    # ---- paths -------------------------------------------------------------------------------------
    def demos(self, task: str | None = None) -> Path:
        return self.out / "demos" if task is None else self.out / "demos" / task

    def run_dir(self, policy: str) -> Path:
        return self.out / "runs" / policy

    def eval_dir(self, policy: str, task: str, hide_touch: bool = False) -> Path:
        return self.out / "evals" / (f"{policy}-touch-hidden" if hide_touch else policy) / task

    def _done(self, cell: str) -> Path:
        return self.out / "cells" / (cell.replace(":", "__") + ".json")

    def result(self, cell: str) -> dict | None:
        path = self._done(cell)
        return json.loads(path.read_text()) if path.is_file() else None

    def _finish(self, cell: str, result: dict) -> dict:
        atomic.write_json(self._done(cell), result)
        return result

    # ---- cells -------------------------------------------------------------------------------------
    def check_folder(self) -> None:
        """Refuse an output folder that holds a run of another recipe (and write this recipe's file into a
        new one): what every cell shares must not change between runs into one folder; policies may be
        added, but not trained otherwise under the same name."""
        self.out.mkdir(parents=True, exist_ok=True)
        recipe_file = self.out / "recipe.json"
        shared = {k: v for k, v in _recipe_json(self.recipe).items() if k not in ("policies", "touch_hidden")}
        # a folder written before a field existed ran with that field's default, or as BEFORE_FIELD says
        defaults = {k: v for k, v in {**_recipe_json(Recipe()), **BEFORE_FIELD}.items() if k in shared}
        if recipe_file.is_file() and {**defaults, **json.loads(recipe_file.read_text())} != shared:
            raise ValueError(
                f"{self.out} holds a benchmark run with another recipe ({recipe_file}: "
                f"{recipe_file.read_text()}); use another --out or remove it"
            )
        if not recipe_file.is_file():
            atomic.write_json(recipe_file, shared)
        for p in self.recipe.policies:
            done = self.result(f"train:{p.name}")
            # cells written before replicates existed were trained with seed 0
            if done is not None and (done["preset"], done["steps"], done.get("seed", 0)) != (
                p.preset,
                p.steps,
                p.seed,
            ):
                raise ValueError(
                    f"{p.name} was trained in {self.out} as {done['preset']} for {done['steps']} steps "
                    f"with seed {done.get('seed', 0)}, the recipe asks for {p.preset} for {p.steps} steps "
                    f"with seed {p.seed}"
                )

    def run(self, cells: list[str] | None = None) -> dict:
        self.check_folder()
        todo = select_cells(self.recipe, cells)
        version = code_version()  # the code this process runs: a checkout changed meanwhile is not it
        for i, cell in enumerate(todo, 1):
            if self.result(cell) is not None:
                self.log(f"[{i}/{len(todo)}] {cell}: done before, kept")
                continue
            self.log(f"[{i}/{len(todo)}] {cell} ...")
            t0, c0 = time.time(), _cpu_seconds()
            kind, *rest = cell.split(":")
            try:
                if kind == "record":
                    result = self.record(rest[0])
                elif kind == "takeover":
                    result = self.takeover(rest[0])
                elif kind == "train":
                    result = self.train(rest[0])
                else:
                    result = self.evaluate(rest[0], rest[1], hide_touch=kind == "eval-hidden")
            except Interrupted:  # only a training cell stops this way, keeping its checkpoint
                self._add_time_before(rest[0], time.time() - t0, _cpu_seconds() - c0)
                raise
            wall, cpu, parts = time.time() - t0, _cpu_seconds() - c0, 1
            if kind == "train":  # a resumed training counts the time of its interrupted runs too
                before = self._time_before(rest[0])
                wall, cpu, parts = wall + before["wall_s"], cpu + before["cpu_s"], parts + before["parts"]
                result["runs"] = parts
            result.update(wall_s=wall, cpu_s=cpu, commit=version)
            self._finish(cell, result)
            self.log(f"[{i}/{len(todo)}] {cell}: {result.get('line', 'done')} ({result['wall_s']:.0f} s)")
        return self.write_results()

    def _time_before(self, policy: str) -> dict:
        """Wall and CPU seconds of the interrupted runs of a training cell so far (a run killed without
        SIGINT/SIGTERM writes nothing: its time is lost)."""
        path = self.run_dir(policy) / "interrupted_time.json"
        return json.loads(path.read_text()) if path.is_file() else {"wall_s": 0.0, "cpu_s": 0.0, "parts": 0}

    def _add_time_before(self, policy: str, wall_s: float, cpu_s: float) -> None:
        t = self._time_before(policy)
        t = {"wall_s": t["wall_s"] + wall_s, "cpu_s": t["cpu_s"] + cpu_s, "parts": t["parts"] + 1}
        atomic.write_json(self.run_dir(policy) / "interrupted_time.json", t)

    def record(self, task: str) -> dict:
        from deco.sim.record import record_demos

        out = self.demos(task)
        if out.exists():
            shutil.rmtree(out)  # a half-written recording is redone whole
        r = self.recipe
        summary = record_demos(
            task,
            r.demos,
            out,
            seed=0,
            image_size=r.image_size,
            overwrite=True,
            action_noise=r.action_noise,
            noise_hold=r.n_action_steps,
        )
        return {"line": f"{summary['episodes']} demos, {summary['frames']} frames", **summary}

    def takeover(self, task: str) -> dict:
        """The expert's takeovers from `Recipe.takeover_from`'s policy on `task`, into demos/TASK-takeover."""
        from deco.eval.rollout import checkpoint_policy
        from deco.sim.record import record_takeovers

        r = self.recipe
        folder, _, policy = str(r.takeover_from).rpartition(":")
        cell = Path(folder) / "cells" / f"train__{policy}.json"
        if not cell.is_file():
            raise FileNotFoundError(f"takeover_from {r.takeover_from!r}: no trained {policy} there ({cell})")
        trained = json.loads(cell.read_text())
        base = trained["base_checkpoint"] or trained["checkpoint"]
        factory = functools.partial(
            checkpoint_policy, base, trained["adapter"], n_action_steps=r.n_action_steps
        )
        out = self.demos(f"{task}-takeover")
        if out.exists():
            shutil.rmtree(out)  # a half-written recording is redone whole
        summary = record_takeovers(
            factory,
            task,
            r.takeover_episodes,
            out,
            seed=TAKEOVER_SEED,
            image_size=r.image_size,
            overwrite=True,
            max_delay=r.takeover_delay,
        )
        steps = summary.get("takeover_steps", [])
        median = sorted(steps)[len(steps) // 2] if steps else None
        line = f"{summary['episodes']} takeovers, {summary['frames']} frames, taken over at step {median} (median)"
        return {"line": line, "checkpoint": base, "adapter": trained["adapter"], **summary}

    def train(self, name: str) -> dict:
        from deco.config import ModelConfig, get_preset
        from deco.model import count_parameters
        from deco.train.trainer import RunSpec, Trainer, latest_checkpoint

        spec = self.specs[name]
        preset = get_preset(spec.preset)
        run = self.run_dir(name)
        init_from = None
        if spec.base is not None:
            init_from = str(self.result(f"train:{spec.base}")["checkpoint"])
        steps = spec.steps
        train_cfg = replace(
            preset.train,
            seed=spec.seed,
            val_every=max(steps // 4, 1),
            save_every=max(steps // 4, 1),
            # The plug-in stage trains on cached image tokens of the frozen trunk: no augmentation.
            augment=preset.train.augment and preset.train.stage != "plugin",
            num_workers=min(preset.train.num_workers, 1),
            contact_weight=self.recipe.contact_weight,
            state_noise=self.recipe.state_noise if isinstance(preset.model, ModelConfig) else 0.0,
        )
        resume = latest_checkpoint(run) is not None
        trainer = Trainer(
            RunSpec(
                preset=preset.name,
                model=preset.model,
                train=train_cfg,
                data=str(self.demos()),
                out=run,
                steps=steps,
                init_from=init_from,
                resume=resume,
                device=self.recipe.device,
                progress=True,
            )
        )
        trainer.setup()
        t0, start = time.time(), trainer.step
        trainer.fit()
        if trainer.stopped:
            raise Interrupted(f"training {name} was interrupted; its checkpoint is in {run}")
        ckpt = latest_checkpoint(run)
        adapter = run / "adapter" if trainer.cfg.stage == "plugin" else None
        steps_per_s = (trainer.step - start) / max(time.time() - t0, 1e-9)
        return {
            "line": f"{steps} steps, {steps_per_s:.2f} steps/s",
            "checkpoint": str(ckpt),
            "adapter": str(adapter) if adapter else None,
            "base_checkpoint": init_from,
            "preset": preset.name,
            "params_total": count_parameters(trainer.model),
            "params_trainable": count_parameters(trainer.model, trainable_only=True),
            "steps": steps,
            "seed": spec.seed,
            "steps_per_s": steps_per_s,
            "resumed": resume,
        }

    def evaluate(self, name: str, task: str, hide_touch: bool = False) -> dict:
        from deco.eval.report import summarize, write_report
        from deco.eval.rollout import checkpoint_policy, run_episodes

        trained = self.result(f"train:{name}")
        base = trained["base_checkpoint"] or trained["checkpoint"]
        adapter = trained["adapter"]
        factory = functools.partial(
            checkpoint_policy,
            base,
            adapter,
            n_action_steps=self.recipe.n_action_steps,
            hide_touch=hide_touch,
            clamp_state=self.recipe.clamp_state,
        )
        out = self.eval_dir(name, task, hide_touch)
        results = run_episodes(
            factory,
            task,
            self.recipe.eval_episodes,
            EVAL_SEED,
            video_dir=out / "videos",
            n_videos=1,
            image_size=self.recipe.image_size,
            batch_size=self.eval_batch,
            episode_noise=self.recipe.episode_noise,
        )
        extra = {
            "policy": name,
            "checkpoint": base,
            "adapter": adapter,
            "batch": self.eval_batch,
            "hide_touch": hide_touch,
            "clamp_state": self.recipe.clamp_state,
            "episode_noise": self.recipe.episode_noise,
        }
        write_report(results, out, task=task, extra=extra)
        summary = {k: v for k, v in summarize(results, task).items() if k != "table"}
        line = f"{summary['successes']}/{summary['episodes']} successes"
        return {"line": line, **summary, "batch": self.eval_batch, "hide_touch": hide_touch}

    # ---- results -----------------------------------------------------------------------------------
    def write_results(self) -> dict:
        rows = []
        for p in self.recipe.policies:
            trained = self.result(f"train:{p.name}")
            cpu = trained["cpu_s"] if trained else None
            if trained and p.base and self.result(f"train:{p.base}"):
                cpu_base = self.result(f"train:{p.base}")["cpu_s"]
            else:
                cpu_base = None
            # the policy's rows, then its rows with the touch hidden
            evals = [("eval", p.name, t) for t in self.recipe.tasks]
            evals += [
                ("eval-hidden", f"{n}, {HIDDEN}", t) for n, t in hidden_evals(self.recipe) if n == p.name
            ]
            for kind, label, t in evals:
                rows.append(
                    {
                        "policy": label,
                        "preset": p.preset,
                        "task": t,
                        "trainable_params": trained["params_trainable"] if trained else None,
                        "total_params": trained["params_total"] if trained else None,
                        "train_steps": p.steps,
                        "train_cpu_s": cpu,
                        "base_train_cpu_s": cpu_base,
                        "eval": self.result(f"{kind}:{p.name}:{t}"),
                    }
                )
        record = {t: self.result(f"record:{t}") for t in self.recipe.tasks}
        takeover = (
            {t: self.result(f"takeover:{t}") for t in self.recipe.tasks} if self.recipe.takeover_from else {}
        )
        paired = self.paired()
        results = {
            "recipe": _recipe_json(self.recipe),
            "machine": _machine(),
            "eval_seed": EVAL_SEED,
            "record": record,
            "takeover": takeover,
            "rows": rows,
            "paired": paired,
            "cpu_s_total": sum(
                r["cpu_s"] for c in cell_names(self.recipe) if (r := self.result(c)) is not None
            ),
        }
        atomic.write_json(self.out / "results.json", results)
        atomic.write_text(self.out / "results.md", results_table(results) + paired_table(paired))
        atomic.write_json(self.out / "results.readme.json", readme_json(results))
        plot_results(results, self.out / "results.png")
        return results

    def _outcomes(self, policy: str, task: str, hide_touch: bool = False) -> dict[int, bool] | None:
        """seed -> success of one evaluation cell's episodes (None when it has not run)."""
        kind = "eval-hidden" if hide_touch else "eval"
        info = self.eval_dir(policy, task, hide_touch) / "eval_info.json"
        if self.result(f"{kind}:{policy}:{task}") is None or not info.is_file():
            return None
        return {int(e["seed"]): bool(e["success"]) for e in json.loads(info.read_text())["episodes"]}

    def paired(self) -> list[dict]:
        """Each plug-in policy against its base and against itself with the touch hidden, task by task, on
        the same seeds (deco.eval.report.paired_outcomes): which episodes the adapter wins or loses."""
        from deco.eval.report import paired_outcomes

        hidden = set(hidden_evals(self.recipe))
        out = []
        for p in self.recipe.policies:
            if p.base is None:
                continue
            for t in self.recipe.tasks:
                mine = self._outcomes(p.name, t)
                others = [(p.base, self._outcomes(p.base, t))]
                if (p.name, t) in hidden:
                    others.append((f"{p.name}, {HIDDEN}", self._outcomes(p.name, t, hide_touch=True)))
                for label, theirs in others:
                    if mine is not None and theirs is not None:
                        out.append({"a": p.name, "b": label, "task": t, **paired_outcomes(mine, theirs)})
        return out


def paired_table(paired: list[dict]) -> str:
    """The markdown table of `LearningBenchmark.paired` (empty when there is nothing to pair)."""
    if not paired:
        return ""
    lines = [
        "",
        "Paired on the same seeds (exact McNemar p: how likely so lopsided a split of the seeds where the two "
        "differ is if neither is better):",
        "",
        "| task | A | B | seeds | both succeed | only A | only B | McNemar p |",
        "|---|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in paired:
        lines.append(
            f"| `{r['task']}` | {r['a']} | {r['b']} | {r['seeds']} | {r['both']} | {r['only_a']} | {r['only_b']} "
            f"| {r['p_mcnemar']:.2g} |"
        )
    return "\n".join(lines) + "\n"


def _cpu_seconds() -> float:
    """CPU seconds of this process (all its threads) and of its finished child processes."""
    import resource

    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + children.ru_utime + children.ru_stime


def _recipe_json(recipe: Recipe) -> dict:
    d = asdict(recipe)
    d["tasks"] = list(recipe.tasks)
    d["image_size"] = list(recipe.image_size)
    return d


def _machine() -> dict:
    import torch

    return {
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "date": time.strftime("%Y-%m-%d"),
    }


def _pct(x: float) -> str:
    return f"{100 * x:.0f}%"


# The results table's columns. "mean steps" is the mean episode length (a success ends an episode, so a
# policy that slams a part home shows few steps); "steps slowed" is the share of all steps at which
# DECO-Sim slowed a joint target that moved faster than its servos allow (deco.sim.robot.MAX_JOINT_SPEED);
# "first touch" is the median over the episodes of how far the touching hand's palm moved over the control
# step that brought its pads' first reading (a touch-guided stop needs a slow arrival: the scripted experts
# arrive at under 1 mm/step), with the median peak force the pads read.
TABLE_COLUMNS = (
    "policy",
    "task",
    "success",
    "Wilson 95%",
    "stages reached",
    "mean steps",
    "steps slowed",
    "first touch",
    "trainable params",
    "train CPU",
)
TABLE_ALIGN = ("left", "left", "left", "left", "left", "right", "right", "right", "right", "right")
_ALIGN = {"left": "---", "right": "---:"}


def _first_touch(contact: dict | None) -> str:
    """The "first touch" cell: blank for evaluations made before the simulator reported contact."""
    if contact is None:
        return ""
    if not contact["touched_episodes"]:
        return "no touch"
    return f"{contact['first_touch_speed_median']:.1f} mm/step, peak {contact['peak_pad_force_median']:.1f} N"


def results_table(results: dict) -> str:
    """The markdown table of a benchmark's results.json (one row per policy and task)."""
    lines = ["| " + " | ".join(TABLE_COLUMNS) + " |", "|" + "|".join(_ALIGN[a] for a in TABLE_ALIGN) + "|"]
    for r in results["rows"]:
        ev = r["eval"]
        if ev is None:
            cells = ["not run", "", "", "", "", ""]
        else:
            lo, hi = ev["ci95"]
            stages = ", ".join(f"{s['name']} {s['reached']}" for s in ev["per_stage"])
            # Evaluations made before DECO-Sim limited joint speeds have no count: left blank, not zero.
            slowed = ev.get("rate_limited_steps")
            steps = ev["mean_steps"] * ev["episodes"]
            cells = [
                f"{ev['successes']}/{ev['episodes']} ({_pct(ev['success_rate'])})",
                f"[{_pct(lo)}, {_pct(hi)}]",
                stages,
                f"{ev['mean_steps']:.0f}",
                "" if slowed is None else f"{100 * slowed / max(steps, 1):.1f}%",
                _first_touch(ev.get("contact")),
            ]
        params = f"{r['trainable_params']:,}" if r["trainable_params"] is not None else ""
        cpu = f"{r['train_cpu_s'] / 60:.0f} min" if r["train_cpu_s"] is not None else ""
        lines.append(f"| {r['policy']} | `{r['task']}` | " + " | ".join(cells) + f" | {params} | {cpu} |")
    return "\n".join(lines) + "\n"


def code_version() -> str:
    """`git rev-parse HEAD` of the package's checkout (+ "-dirty" with uncommitted changes), or "unknown"."""
    import subprocess

    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=here, capture_output=True, text=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("-dirty" if dirty else "")


def readme_json(results: dict) -> dict:
    """The results as a table for `benchmarks/readme_tables.py` (one row per policy and task)."""
    commits = sorted({r["eval"].get("commit", "unknown") for r in results["rows"] if r["eval"]})
    m = results["machine"]
    ran = {
        **results,
        "rows": [r for r in results["rows"] if r["eval"] is not None],
    }  # cells not run: left out
    table = results_table(ran).splitlines()[2:]
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in table]
    return {
        "commit": ", ".join(commits) or "unknown",
        "date": m["date"],
        "machine": f"{m['cpus']}-CPU {m['processor']}, torch {m['torch']}, {m['threads']} threads",
        "columns": list(TABLE_COLUMNS),
        "align": list(TABLE_ALIGN),
        "rows": rows,
    }


def plot_results(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    tasks = results["recipe"]["tasks"]
    policies = list(dict.fromkeys(r["policy"] for r in results["rows"]))
    fig, ax = plt.subplots(figsize=(max(6, 1.6 * len(tasks) * max(1, len(policies)) / 3), 4))
    width = 0.8 / max(1, len(policies))
    x = np.arange(len(tasks))
    for k, name in enumerate(policies):
        rates, errs = [], [[], []]
        for t in tasks:
            ev = next((r["eval"] for r in results["rows"] if r["policy"] == name and r["task"] == t), None)
            rate = ev["success_rate"] if ev else 0.0
            lo, hi = ev["ci95"] if ev else (0.0, 0.0)
            rates.append(100 * rate)
            errs[0].append(100 * (rate - lo))
            errs[1].append(100 * (hi - rate))
        ax.bar(x + (k - (len(policies) - 1) / 2) * width, rates, width, yerr=errs, capsize=2, label=name)
    ax.set_xticks(x, tasks)
    ax.set_ylabel("success rate (%), Wilson 95% interval")
    ax.set_ylim(0, 105)
    ax.set_title(f"DECO-Sim learning benchmark ({results['recipe']['eval_episodes']} unseen seeds per cell)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize="small")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
