"""The paper's tasks in MuJoCo: fixtures, scripted tool paths, physical success tests.

``TASKS`` maps each task name to its :class:`~skilladapt.sim.tasks.base.Task`:
``peg_2mm``, ``peg_4mm``, ``peg_8mm``, ``peg_12mm`` (peg-in-hole, clearance per side), ``hammer``,
``screwdriver``, ``bread``, ``spoon``, ``wrench``, ``glass``. ``get_task(name)`` raises
:class:`~skilladapt.errors.UnknownObjectError` listing them.
"""

from __future__ import annotations

from types import MappingProxyType

from skilladapt.errors import UnknownObjectError
from skilladapt.sim.tasks.base import Monitor, Task, TaskResult, fixture_pose
from skilladapt.sim.tasks.bread import BreadTask
from skilladapt.sim.tasks.glass import GlassTask
from skilladapt.sim.tasks.hammer import HammerTask
from skilladapt.sim.tasks.peg import PEG_TASKS, PegInHoleTask
from skilladapt.sim.tasks.screwdriver import ScrewdriverTask
from skilladapt.sim.tasks.spoon import SpoonTask
from skilladapt.sim.tasks.wrench import WrenchTask

TASKS: MappingProxyType[str, Task] = MappingProxyType(
    {
        t.name: t
        for t in (*PEG_TASKS, HammerTask(), ScrewdriverTask(), BreadTask(), SpoonTask(), WrenchTask(), GlassTask())
    }
)


def get_task(name: str) -> Task:
    """The task called ``name``; raises :class:`UnknownObjectError` listing the known tasks."""
    try:
        return TASKS[name]
    except (KeyError, TypeError):
        raise UnknownObjectError(f"unknown task {name!r}; known tasks: {', '.join(TASKS)}") from None


__all__ = [
    "TASKS",
    "BreadTask",
    "GlassTask",
    "HammerTask",
    "Monitor",
    "PegInHoleTask",
    "ScrewdriverTask",
    "SpoonTask",
    "Task",
    "TaskResult",
    "WrenchTask",
    "fixture_pose",
    "get_task",
]
