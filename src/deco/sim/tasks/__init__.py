"""DECO-Sim tasks, from weakly to strongly tactile, mirroring the paper's task families.

Registered now:
    pick_place  the left hand drags a plate to the middle, the right hand puts a can on it (weakly tactile)
    lid_press   press a spring-loaded lid until its hidden latch engages, then let go (strongly tactile)

Planned, on the same `Task` base class (scene bodies, seeded `reset`, `after_step` mechanics, `evaluate`
returning success/stage/failure, and a scripted expert):
    sorting     objects on a moving conveyor (a kinematic slide joint driven in `after_step`), each picked
                and dropped into the bin of its colour by the hand on that side
    insertion   a bimanual plug and socket, the plug occluding the socket at the end; success when the
                plug's depth in the socket passes a threshold, stages pick / align / insert
"""

from __future__ import annotations

from deco.sim.tasks.base import Task, TaskStatus
from deco.sim.tasks.lid_press import LidPress
from deco.sim.tasks.pick_place import PickPlace

TASKS: dict[str, type[Task]] = {cls.name: cls for cls in (PickPlace, LidPress)}


def get_task(name: str) -> Task:
    """A fresh task instance by name."""
    if name not in TASKS:
        import difflib

        close = difflib.get_close_matches(name, TASKS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise KeyError(f"unknown DECO-Sim task {name!r}{hint} Known tasks: {sorted(TASKS)}")
    return TASKS[name]()


__all__ = ["TASKS", "LidPress", "PickPlace", "Task", "TaskStatus", "get_task"]
