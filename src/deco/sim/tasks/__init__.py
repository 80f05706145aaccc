"""DECO-Sim tasks, from weakly to strongly tactile, mirroring the paper's task families.

Registered now:
    pick_place   the left hand drags a plate to the middle, the right hand puts a block on it (weakly
                 tactile: the control)
    lid_press    press a lid just hard enough for its hidden latch: the band is set by the lid's spring,
                 which only the pads feel; over-pressing jams it (strongly tactile)
    plug_insert  push a plug into an opaque socket until it seats at a hidden depth, felt as a force rise;
                 pushing on breaks it (strongly tactile)
    probe_button feel which of three stiffnesses a sample has with the right hand, then press the
                 matching button with it (strongly tactile: one discrete fact only the pads tell)

Planned, on the same `Task` base class: `sorting` (objects on a moving conveyor, each dropped into the
bin of its colour). Scripted experts live in `deco.sim.experts`, which imports the tasks, never the
other way round.
"""

from __future__ import annotations

from deco.sim.tasks.base import Task, TaskStatus
from deco.sim.tasks.lid_press import LidPress
from deco.sim.tasks.pick_place import PickPlace
from deco.sim.tasks.plug_insert import PlugInsert
from deco.sim.tasks.probe_button import ProbeButton

TASKS: dict[str, type[Task]] = {cls.name: cls for cls in (PickPlace, LidPress, PlugInsert, ProbeButton)}


def get_task(name: str) -> Task:
    """A fresh task instance by name."""
    if name not in TASKS:
        import difflib

        close = difflib.get_close_matches(name, TASKS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise KeyError(f"unknown DECO-Sim task {name!r}{hint} Known tasks: {sorted(TASKS)}")
    return TASKS[name]()


__all__ = ["TASKS", "LidPress", "PickPlace", "PlugInsert", "ProbeButton", "Task", "TaskStatus", "get_task"]
