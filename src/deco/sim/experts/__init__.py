"""Scripted experts for the DECO-Sim tasks, and their touch-blind versions.

Layering: `deco.sim.tasks` knows nothing of experts or environments; an expert imports its task and
drives any environment that has `model`, `data` and `task` (`deco.sim.env.DecoSimEnv`).
"""

from __future__ import annotations

from collections.abc import Mapping

from deco.sim.experts.base import ScriptedExpert, SimHandle
from deco.sim.experts.lid_press import LidPressExpert
from deco.sim.experts.pick_place import PickPlaceExpert
from deco.sim.experts.plug_insert import PlugInsertExpert

EXPERTS: dict[str, type[ScriptedExpert]] = {
    "pick_place": PickPlaceExpert,
    "lid_press": LidPressExpert,
    "plug_insert": PlugInsertExpert,
}


def make_expert(env: SimHandle, blind: Mapping[str, float] | None = None) -> ScriptedExpert:
    """The scripted expert of the environment's task; `blind` gives its open-loop touch stand-ins."""
    name = env.task.name
    if name not in EXPERTS:
        raise KeyError(f"no scripted expert for task {name!r}; experts exist for {sorted(EXPERTS)}")
    return EXPERTS[name](env, blind=blind)


__all__ = ["EXPERTS", "ScriptedExpert", "SimHandle", "make_expert"]
