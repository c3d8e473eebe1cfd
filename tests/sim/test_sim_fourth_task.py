"""A fourth task is one file: a toy ``reach`` task (walk to a marker) registered here trains with no other edit."""

from __future__ import annotations

import numpy as np
import pytest
from tiny_configs import synthetic_reference, tiny_train_config

from padhoi.rl.configuration_rl import ExpertsConfig, RolloutsConfig, TaskTrainConfig
from padhoi.rl.train import ExpertTrainer
from padhoi.sim.configuration_sim import default_task_config
from padhoi.sim.observations import BatchState
from padhoi.sim.scene import SceneObject, box_object
from padhoi.sim.tasks import TASK_REGISTRY, fallback_objects, get_task, register_task, task_names
from padhoi.sim.tasks.base import StaticObjectTask, TaskContext, approach_speed_reward


class ReachTask(StaticObjectTask):
    """Walk to a 0.2 m marker cube: r = 0.6 exp(-2 d²) + 0.4 approach speed on the pelvis-to-marker xy distance."""

    name = "reach"
    text = "A person walks to a marker."
    reward_weights = {"pos": 0.6, "vel": 0.4}
    object_families = ("marker",)
    scene_defaults = {"episode_frames": 40, "start_distance": (1.0, 2.0)}

    def sample_goal(self, cfg, obj, object_pos, object_yaw, rng) -> np.ndarray:
        return np.array([object_pos[0], object_pos[1], 0.9])

    def fallback_object(self, k: int, rng: np.random.Generator) -> SceneObject:
        return box_object((0.2, 0.2, 0.2), object_id=f"marker_{k}", family="marker")

    def reward_terms(self, state: BatchState, ctx: TaskContext) -> dict[str, np.ndarray]:
        root = state.body_pos[:, 0]
        d2 = ((ctx.goal[:, :2] - root[:, :2]) ** 2).sum(-1)
        vel = approach_speed_reward(root[:, :2], state.body_linvel[:, 0, :2], ctx.goal[:, :2])
        return {"pos": np.exp(-2.0 * d2), "vel": vel}

    def success(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        return ((ctx.goal[:, :2] - state.body_pos[:, 0, :2]) ** 2).sum(-1) < 0.4**2

    def strict_condition(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        return self.success(state, ctx)


@pytest.fixture
def reach_task():
    register_task(ReachTask)
    yield ReachTask
    TASK_REGISTRY.pop("reach", None)


def test_a_task_in_one_file_registers_configures_and_trains(tmp_path, reach_task):
    assert task_names()[:3] == ("carry", "sit", "climb") and task_names()[-1] == "reach"
    assert get_task("reach").name == "reach" and len(fallback_objects("reach", 3)) == 3
    cfg = default_task_config("reach")
    assert cfg.episode_frames == 40 and cfg.start_distance == (1.0, 2.0)
    assert ExpertsConfig(tasks=("reach",)).task_config("reach") == TaskTrainConfig()
    assert RolloutsConfig(episodes={"reach": 3}).episodes_for("reach") == 3
    tiny = tiny_train_config(eval_every_samples=10**9, checkpoint_every_samples=64, curriculum=())
    assert [s.name for s in tiny.stages("reach")] == ["full"]  # the base Task's default curriculum
    ref = synthetic_reference()
    tr = ExpertTrainer("reach", tiny, tmp_path, reference=ref)
    out = tr.train(256)
    tr.close()
    assert out["samples"] == 256 and (tmp_path / "reach" / "latest" / "state.json").exists()


def test_unknown_and_duplicate_tasks_are_refused_by_name(reach_task):
    with pytest.raises(ValueError, match="'fly' is not a task"):
        default_task_config("fly")
    with pytest.raises(ValueError, match="not a task"):
        RolloutsConfig(episodes={"fly": 3})

    class OtherReach(ReachTask):
        pass

    with pytest.raises(ValueError, match="already registered"):
        register_task(OtherReach)


def test_old_per_task_expert_sections_name_their_new_place():
    with pytest.raises(ValueError, match="experts.sit: per-task settings live under experts.train.sit"):
        ExpertsConfig.model_validate({"sit": {"total_samples": 10}})
