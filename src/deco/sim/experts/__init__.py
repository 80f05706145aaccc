"""Scripted experts for the DECO-Sim tasks, and their touch-blind versions.

Layering: `deco.sim.tasks` knows nothing of experts or environments; an expert imports its task and
drives any environment that has `model`, `data` and `task` (`deco.sim.env.DecoSimEnv`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from deco.sim.experts.base import ScriptedExpert, SimHandle
from deco.sim.experts.lid_press import LidPressExpert
from deco.sim.experts.pick_place import PickPlaceExpert
from deco.sim.experts.plug_insert import PlugInsertExpert
from deco.sim.experts.probe_button import ProbeButtonExpert

EXPERTS: dict[str, type[ScriptedExpert]] = {
    "pick_place": PickPlaceExpert,
    "lid_press": LidPressExpert,
    "plug_insert": PlugInsertExpert,
    "probe_button": ProbeButtonExpert,
}


def make_expert(env: SimHandle, blind: Mapping[str, float] | None = None) -> ScriptedExpert:
    """The scripted expert of the environment's task; `blind` gives its open-loop touch stand-ins."""
    name = env.task.name
    if name not in EXPERTS:
        raise KeyError(f"no scripted expert for task {name!r}; experts exist for {sorted(EXPERTS)}")
    return EXPERTS[name](env, blind=blind)


def count_successes(env: Any, expert: ScriptedExpert, seeds: Iterable[int]) -> int:
    """Successful episodes of `expert` on `env` (a `DecoSimEnv`), one whole episode per seed."""
    ok = 0
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        expert.reset()
        while True:
            obs, _, terminated, truncated, info = env.step(expert.select_action(obs))
            if terminated or truncated:
                break
        ok += bool(info["success"])
    return ok


__all__ = ["EXPERTS", "ScriptedExpert", "SimHandle", "count_successes", "make_expert"]
