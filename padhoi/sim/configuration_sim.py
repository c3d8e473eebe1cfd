"""Configs of the physics world: the shared ``sim`` section and per-task scene/episode settings."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, create_model, field_validator, model_validator

from padhoi.configuration_base import StrictConfig

JOINT_GROUPS: tuple[str, ...] = ("abdomen", "neck", "shoulder", "elbow", "hip", "knee", "ankle")


class JointGains(StrictConfig):
    """Per joint-group PD stiffness (N·m/rad), damping (N·m·s/rad) and torque limit (N·m)."""

    abdomen: tuple[float, float, float] = Field(
        (600.0, 60.0, 250.0), description="kp N·m/rad, kd N·m·s/rad, max torque N·m"
    )
    neck: tuple[float, float, float] = Field((200.0, 20.0, 60.0), description="kp, kd, max torque")
    shoulder: tuple[float, float, float] = Field((400.0, 40.0, 150.0), description="kp, kd, max torque")
    elbow: tuple[float, float, float] = Field((300.0, 30.0, 120.0), description="kp, kd, max torque")
    hip: tuple[float, float, float] = Field((600.0, 60.0, 300.0), description="kp, kd, max torque")
    knee: tuple[float, float, float] = Field((600.0, 60.0, 300.0), description="kp, kd, max torque")
    ankle: tuple[float, float, float] = Field(
        (1000.0, 100.0, 300.0),
        description="kp, kd, max torque; kp must exceed m·g·h ≈ 500 N·m/rad to stand unassisted",
    )

    @model_validator(mode="after")
    def _positive(self) -> JointGains:
        for name in JOINT_GROUPS:
            kp, kd, tmax = getattr(self, name)
            if kp <= 0 or kd < 0 or tmax <= 0:
                raise ValueError(f"sim.gains.{name} = {(kp, kd, tmax)}: need kp > 0, kd >= 0, max torque > 0")
        return self


class SimConfig(StrictConfig):
    """Shared ``sim`` section: physics of the 15-body PD humanoid (read by experts and rollouts)."""

    physics_dt: float = Field(
        1.0 / 120.0, gt=0, le=0.02, description="physics timestep, seconds (paper: 1/120)"
    )
    control_hz: float = Field(30.0, gt=0, description="policy / PD-target rate, Hz (paper: 30)")
    integrator: Literal["implicitfast", "implicit", "euler", "rk4"] = Field(
        "implicitfast",
        description="MuJoCo integrator; implicitfast integrates PD damping implicitly (stable, fast)",
    )
    knee_dof: Literal[1, 3] = Field(3, description="knee DoF: 3 (32 actions, paper) or 1 (28 actions)")
    gains: JointGains = Field(default_factory=JointGains, description="PD gains per joint group")
    armature: float = Field(0.02, ge=0, description="joint armature, kg·m² (stabilises light distal links)")
    action_scale: float = Field(
        1.0,
        gt=0,
        description="PD-target offset per unit action, as a fraction of the joint's half range (rad)",
    )
    hand_shape: Literal["box", "sphere"] = Field(
        "box", description="hand geom: palm box (stable grasps) or sphere"
    )
    hand_friction: float = Field(1.5, gt=0, description="sliding friction coefficient of the hand geoms")
    foot_friction: float = Field(1.0, gt=0, description="sliding friction coefficient of the feet")
    floor_friction: float = Field(1.0, gt=0, description="sliding friction coefficient of the floor")
    self_collision: bool = Field(True, description="collide non-adjacent humanoid bodies with each other")
    solver_iterations: int = Field(20, ge=1, le=200, description="Newton solver iterations per physics step")
    num_threads: int = Field(0, ge=0, description="physics threads for the batched env; 0 = all CPU cores")
    physics_backend: Literal["threads", "serial", "warp"] = Field(
        "threads",
        description="how the VecEnv steps N scenes: a thread pool over mj_step (GIL released), serial, or all "
        "worlds at once on a MuJoCo Warp device (padhoi.sim.warp_physics; needs the 'warp' extra)",
    )
    warp_device: str | None = Field(
        None,
        description="Warp device for physics_backend='warp': 'cpu', 'cuda', 'cuda:1'; None = Warp's default "
        "(the first GPU when there is one)",
    )

    @property
    def substeps(self) -> int:
        """Physics steps per control step (integer by validation)."""
        return int(round(1.0 / (self.physics_dt * self.control_hz)))

    @property
    def control_dt(self) -> float:
        return self.substeps * self.physics_dt

    @model_validator(mode="after")
    def _integer_substeps(self) -> SimConfig:
        ratio = 1.0 / (self.physics_dt * self.control_hz)
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(
                f"sim.control_hz={self.control_hz} must divide the physics rate 1/physics_dt={1 / self.physics_dt:g} Hz "
                "into a whole number of substeps (e.g. 30 Hz with 1/120 s)"
            )
        return self


class TaskConfig(StrictConfig):
    """Scene randomisation and episode rules of one task (defaults: the paper, docs/paper.md#randomisation).

    Use :func:`default_task_config` for each task's paper values.
    """

    task: str = Field(description="task name (a registered task: carry, sit, climb, ...)")
    episode_frames: int = Field(
        300, ge=2, description="episode length in control frames (30 Hz): carry 300, sit/climb 200"
    )
    start_distance: tuple[float, float] = Field(
        (3.0, 4.0),
        description="humanoid start distance from the object centre, metres [min, max] (carry: 3–4 m)",
    )
    goal_distance: tuple[float, float] = Field(
        (1.5, 3.0), description="carry: goal distance from the box's start, metres [min, max] (1.5–3 m)"
    )
    mass_scale: tuple[float, float] = Field(
        (0.7, 1.3), description="object mass multiplier range [min, max] (×catalog mass)"
    )
    friction_range: tuple[float, float] = Field(
        (0.6, 1.2), description="object sliding friction range [min, max]"
    )
    start_clearance: float = Field(
        0.3,
        ge=0,
        description="minimum xy gap between the humanoid start and the object's footprint, metres "
        "(a start inside or against the object is moved outward along its ray from the object centre)",
    )
    max_top_height: float | None = Field(
        None,
        gt=0,
        description="curriculum: draw only objects whose top surface is at most this high, metres (None = all)",
    )
    unseen_object_prob: float | None = Field(
        None,
        ge=0,
        le=1,
        description="data generation: each episode draws from the library's unseen objects with this probability, "
        "else from its seen ones (None = uniform over all, the split ignored); unseen-object episodes go to "
        "the test_unseen split (evaluation's unseen_sim row)",
    )
    face_object_prob: float = Field(
        0.0,
        ge=0,
        le=1,
        description="probability that the humanoid starts facing the object (else uniform heading)",
    )
    back_to_object_prob: float = Field(
        0.0,
        ge=0,
        le=1,
        description="probability that the humanoid starts with its back to the object (heading away from its centre; "
        "sit: turned as a person is before sitting down); face_object_prob + back_to_object_prob <= 1",
    )
    start_arc_deg: float = Field(
        180.0,
        gt=0,
        le=180,
        description="the humanoid starts within ± this angle of the object's front (its +X: where a chair's seat "
        "faces), degrees; 180 = any direction (paper)",
    )
    start_yaw_jitter_deg: float = Field(
        0.0,
        ge=0,
        le=180,
        description="uniform ± jitter added to the facing / back-to-object start heading, degrees",
    )
    terminate_on_success: bool = Field(
        False, description="end the episode early on success (RL); data keeps fixed lengths"
    )
    terminate_on_drop: bool = Field(
        False,
        description="carry (RL): end the episode as a failure once a lifted box is back on the floor away from the goal",
    )
    fall_grace_frames: int = Field(
        5, ge=0, description="frames after reset during which floor contacts do not count as a fall"
    )
    fall_height: float = Field(0.35, ge=0, description="fall when the head is below this height, metres")
    power_coef: float = Field(
        1e-5,
        ge=0,
        description="reward penalty per watt of actuator power Σ|τ·q̇| (exploration noise ≈ 5-10 kW): the env's reward "
        "and the training's combined reward both use it",
    )
    rsi_prob: float = Field(
        0.0, ge=0, le=1, description="probability of reference-state initialisation at reset"
    )
    rsi_clip_goal: bool = Field(
        False,
        description="carry (RL): an episode started from a human-object clip frame gets the clip's own put-down "
        "spot as its goal (the demonstrated delivery, 0-2 m away) instead of a goal_distance sample; other starts keep it",
    )
    tracking_weight: float = Field(
        0.0,
        ge=0,
        le=1,
        description="RL: weight w of the DeepMimic-style tracking reward (padhoi.sim.tracking) against "
        "the clip an episode started from (object-aware RSI) in the goal reward, r_G = (1-w) r_task + w r_track; "
        "episodes not started from a clip keep r_task; 0 = off",
    )
    tracking_max_error_m: float | None = Field(
        None,
        gt=0,
        description="RL: end a tracked episode as a failure once the pelvis or the object is this far from "
        "the clip's reference, metres (DeepMimic early termination); None = never",
    )
    tracking_trigger_m: float | None = Field(
        None,
        gt=0,
        description="RL: an episode not started from a clip starts tracking its object's first clip (from frame 0) once "
        "the pelvis comes within this distance (xy, m) of that frame's pelvis relative to the object, heading within "
        "30° of it (sit: reaching the stand-in-front pose starts the sit-down reference); None = never",
    )
    reward_weights: dict[str, float] | None = Field(
        None,
        description="override some task reward term weights by name (others keep the task's default; the result "
        'is renormalised to sum 1), e.g. carry {"carry_pos": 0.35, "put_down": 0.25}; None = the task\'s weights',
    )

    @field_validator("task")
    @classmethod
    def _known_task(cls, v: str) -> str:
        from padhoi.sim.tasks import check_task_name

        return check_task_name(v, "task_config.task")

    @model_validator(mode="after")
    def _ranges(self) -> TaskConfig:
        for name in ("start_distance", "goal_distance", "mass_scale", "friction_range"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ValueError(f"{self.task}.{name}={(lo, hi)} must satisfy 0 <= min <= max")
        if self.mass_scale[0] <= 0 or self.friction_range[0] <= 0:
            raise ValueError(f"{self.task}.mass_scale and friction_range must be > 0")
        if self.face_object_prob + self.back_to_object_prob > 1 + 1e-9:
            raise ValueError(
                f"{self.task}.face_object_prob + back_to_object_prob = "
                f"{self.face_object_prob + self.back_to_object_prob:g} must be <= 1; lower one of them"
            )
        if self.reward_weights is not None:
            from padhoi.sim.tasks import TASK_REGISTRY
            from padhoi.sim.tasks.base import resolve_reward_weights

            resolve_reward_weights(
                TASK_REGISTRY[self.task].reward_weights, self.reward_weights, f"{self.task}.reward_weights"
            )
        return self


def default_task_config(task: str, **overrides) -> TaskConfig:
    """The paper's scene of ``task`` (its ``Task.scene_defaults``; carry: 300 frames, box 3–4 m away; sit/climb:
    200 frames, 1–3 m) with ``overrides`` applied."""
    from padhoi.sim.tasks import check_task_name, get_task

    check_task_name(task)
    return TaskConfig(task=task, **{**get_task(task).scene_defaults, **overrides})


def _optional_field(info: Any) -> tuple[Any, Any]:
    """``(annotation | None, Field(None, ...))`` keeping the field's constraints and description."""
    ann = Annotated[(info.annotation, *info.metadata)] if info.metadata else info.annotation
    return ann | None, Field(None, description=info.description)


class _Overrides(StrictConfig):
    def set_fields(self) -> dict[str, Any]:
        """The fields this override sets (not None), as ``TaskConfig`` keyword arguments."""
        return {f: v for f in type(self).model_fields if (v := getattr(self, f)) is not None}


SceneOverrides = create_model(
    "SceneOverrides",
    __base__=_Overrides,
    __doc__="Every ``TaskConfig`` field but ``task``, optional: the one override model of a task's scene and episode "
    "rules, used by curriculum stages (``CurriculumStage``), rollouts (``rollouts.scenes.<task>``) and evaluation "
    "(``--scene``). None = keep the task's value; ``set_fields()`` is what an override changes.",
    **{name: _optional_field(info) for name, info in TaskConfig.model_fields.items() if name != "task"},
)


__all__ = ["SimConfig", "JointGains", "TaskConfig", "SceneOverrides", "default_task_config", "JOINT_GROUPS"]
