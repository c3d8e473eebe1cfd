"""Task registry: ``get_task("carry" | "sit" | "climb")``; every task list in padhoi derives from it.

A new task is one file (``sim/tasks/<task>.py``, a :class:`~padhoi.sim.tasks.base.Task` subclass that owns its
terms, observations, success, goal sampling, object families, fallback objects, scene ranges and curriculum) and one
``register_task`` call.
"""

from __future__ import annotations

import numpy as np

from padhoi.sim.scene import SceneObject
from padhoi.sim.tasks.base import Task, TaskContext
from padhoi.sim.tasks.carry import CarryTask
from padhoi.sim.tasks.climb import ClimbTask
from padhoi.sim.tasks.sit import SitTask

TASK_REGISTRY: dict[str, type[Task]] = {}


def register_task(cls: type[Task]) -> type[Task]:
    """Add ``cls`` under ``cls.name`` (registration order = ``task_names()`` order, which seeds rollout chunks: append,
    never reorder). Re-registering the same class is a no-op; another class under a taken name is refused."""
    known = TASK_REGISTRY.get(cls.name)
    if known is not None and known is not cls:
        raise ValueError(
            f"task {cls.name!r} is already registered as {known.__qualname__}; pick another name"
        )
    TASK_REGISTRY[cls.name] = cls
    return cls


for _cls in (CarryTask, SitTask, ClimbTask):
    register_task(_cls)


def task_names() -> tuple[str, ...]:
    """Registered task names, in registration order (carry, sit, climb, then any added task)."""
    return tuple(TASK_REGISTRY)


def get_task(name: str) -> Task:
    """A fresh task instance by name."""
    if name not in TASK_REGISTRY:
        raise ValueError(f"unknown task {name!r}; choose one of {list(TASK_REGISTRY)}")
    return TASK_REGISTRY[name]()


def check_task_name(name: str, where: str = "task") -> str:
    """``name`` if it is a registered task, else a ``ValueError`` naming ``where`` and the choices."""
    if name not in TASK_REGISTRY:
        raise ValueError(f"{where}={name!r} is not a task; choose one of {list(TASK_REGISTRY)}")
    return name


def fallback_objects(task: str, count: int = 8, seed: int = 0) -> list[SceneObject]:
    """The task's small built-in object set (``Task.fallback_object``) for when no ``objects`` artifact is given
    (tests, quick RL starts; production runs use the ``objects`` stage, ``padhoi.objects.load_library``):
    carry: boxes with edges U[0.3, 0.4] m; sit: four-legged chairs with a backrest; climb: 1 × 1 m platforms."""
    t = get_task(task)
    rng = np.random.default_rng(seed)
    return [t.fallback_object(k, rng) for k in range(count)]


__all__ = [
    "Task",
    "TaskContext",
    "get_task",
    "register_task",
    "task_names",
    "check_task_name",
    "fallback_objects",
    "TASK_REGISTRY",
    "CarryTask",
    "SitTask",
    "ClimbTask",
]
