"""Task registry: ``get_task("carry" | "sit" | "climb")``."""

from __future__ import annotations

from padhoi.sim.tasks.base import Task, TaskContext
from padhoi.sim.tasks.carry import CarryTask
from padhoi.sim.tasks.climb import ClimbTask
from padhoi.sim.tasks.sit import SitTask

TASK_REGISTRY: dict[str, type[Task]] = {"carry": CarryTask, "sit": SitTask, "climb": ClimbTask}


def get_task(name: str) -> Task:
    """A fresh task instance by name."""
    if name not in TASK_REGISTRY:
        raise ValueError(f"unknown task {name!r}; choose one of {sorted(TASK_REGISTRY)}")
    return TASK_REGISTRY[name]()


__all__ = ["Task", "TaskContext", "get_task", "TASK_REGISTRY", "CarryTask", "SitTask", "ClimbTask"]
