"""Touch-blind experts: the best open-loop stand-in for each touch decision, chosen by a sweep.

A blind expert runs its task's script with every decision that reads the pads replaced by open-loop
parameters (`ScriptedExpert.blind_grid`). The sweep tries every combination of the grid's values on
seeds of their own, from SWEEP_SEED on, disjoint from the evaluation seeds (`deco sim expert` and
`deco eval` start at 0 and never reach them), and keeps the combination with the most successes (ties go
to the earlier one in grid order). That is the best a policy without touch can do with this script.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from deco.sim.experts import EXPERTS, count_successes, make_expert

SWEEP_SEED = 1_000_000


@dataclass
class BlindSweep:
    task: str
    episodes: int  # per combination
    seed: int
    rows: list[tuple[dict[str, float], int]] = field(default_factory=list)  # (parameters, successes)

    @property
    def best(self) -> dict[str, float]:
        if not self.rows:
            return {}
        return max(self.rows, key=lambda r: r[1])[0]  # max keeps the first of equal counts

    def table(self) -> str:
        if not self.rows or not self.rows[0][0]:
            return f"{self.task}: its expert reads no touch; the blind expert is the expert itself"
        names = list(self.rows[0][0])
        lines = [
            f"blind sweep of {self.task}: {self.episodes} episodes per combination, seeds {self.seed}+",
            " | ".join([*names, "success"]),
        ]
        best = self.best
        for params, ok in self.rows:
            mark = "  <- best" if params == best else ""
            cells = [f"{params[n]:g}" for n in names]
            lines.append(" | ".join([*cells, f"{ok}/{self.episodes}"]) + mark)
        return "\n".join(lines)

    def to_json(self) -> dict:
        return {
            "task": self.task,
            "episodes": self.episodes,
            "seed": self.seed,
            "best": self.best,
            "rows": [{"params": p, "successes": ok} for p, ok in self.rows],
        }


def blind_candidates(task: str) -> list[dict[str, float]]:
    """Every combination of the task's blind grid, in grid order ([{}] when the expert reads no touch)."""
    grid = EXPERTS[task].blind_grid
    names = list(grid)
    return [dict(zip(names, values)) for values in itertools.product(*(grid[n] for n in names))]


def blind_expert(env, params: Mapping[str, float]):
    """A policy factory for `deco.eval.rollout.run_episodes` (bind `params` with functools.partial)."""
    return make_expert(env, blind=params)


def run_blind(task: str, params: Mapping[str, float], seeds: list[int]) -> int:
    """Successes of the blind expert with `params` on `seeds` (physics only, no rendering)."""
    from deco.sim.env import DecoSimEnv

    with DecoSimEnv(task, render=False) as env:
        return count_successes(env, make_expert(env, blind=params), seeds)


def sweep_blind(
    task: str,
    episodes: int = 20,
    seed: int = SWEEP_SEED,
    progress: Callable[[dict[str, float], int], None] | None = None,
) -> BlindSweep:
    """Try every blind combination on `episodes` sweep seeds; the result's `best` is the blind expert."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    sweep = BlindSweep(task=task, episodes=episodes, seed=seed)
    candidates = blind_candidates(task)
    if candidates == [{}]:
        return sweep
    seeds = list(range(seed, seed + episodes))
    for params in candidates:
        ok = run_blind(task, params, seeds)
        sweep.rows.append((params, ok))
        if progress is not None:
            progress(params, ok)
    return sweep
