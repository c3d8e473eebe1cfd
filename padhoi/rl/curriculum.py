"""Curriculum resolution: which ``CurriculumStage`` is active after a number of samples, and the simulator's
``TaskConfig`` in a stage (the task's default with the stage's RSI probability, termination and scene overrides).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from padhoi.rl.configuration_rl import CurriculumStage
from padhoi.sim.configuration_sim import TaskConfig, default_task_config


def stage_at(stages: Sequence[CurriculumStage], samples: int) -> int:
    """Index of the stage active after ``samples`` samples (the last stage once all are passed)."""
    for i, s in enumerate(stages):
        if samples < s.until_samples:
            return i
    return len(stages) - 1


def stage_task_config(task: str, stage: CurriculumStage, base: TaskConfig | None = None) -> TaskConfig:
    """The simulator's ``TaskConfig`` in ``stage`` (validated: e.g. the stage's reward term names against the task)."""
    base = base or default_task_config(task)
    upd: dict[str, Any] = {
        "rsi_prob": stage.rsi_prob,
        "terminate_on_success": stage.terminate_on_success,
        **stage.scene_overrides(),
    }
    try:
        return TaskConfig.model_validate({**base.model_dump(), **upd})
    except ValueError as exc:
        raise ValueError(f"curriculum stage {stage.name!r} of {task}: {exc}") from exc


def replay_configs(
    task: str, stages: Sequence[CurriculumStage], index: int
) -> tuple[list[TaskConfig], float]:
    """The earlier stages' ``TaskConfig``s a training env draws its starts from while stage ``index`` is active, and
    the probability it does (``CurriculumStage.replay``; none when 0)."""
    st = stages[index]
    return ([stage_task_config(task, s) for s in stages[:index]] if st.replay > 0 else []), st.replay
