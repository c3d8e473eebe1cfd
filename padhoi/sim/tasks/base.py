"""Task interface: everything one HOI task knows, in the task's own file (``sim/tasks/<task>.py``).

A task owns its observations, TokenHSI-style reward terms, success and strict success (vectorised over N envs), and
its scene knowledge: the object families it draws, its paper scene ranges (``scene_defaults``, applied by
``default_task_config``), how the episode goal is placed, its built-in fallback objects, its default training
curriculum, the held-out reference its naturalness judge is fit on and its posture figures. Everything else derives
the task list from the registry (``padhoi.sim.tasks.task_names``); a new task is one file plus ``register_task``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from padhoi.geometry.rotations import matrix_to_rot6d
from padhoi.sim.observations import BatchState, to_heading

if TYPE_CHECKING:
    from padhoi.sim.configuration_sim import SimConfig, TaskConfig
    from padhoi.sim.episode import EpisodeRecord
    from padhoi.sim.scene import SceneObject

TARGET_SPEED = 1.5  # m/s, approach speed of the TokenHSI speed terms
FOOT_DOWN_TOLERANCE = 0.05  # m: a foot is on its support when its origin is at most this above ANKLE_HEIGHT
MAX_TORSO_TILT_COS = float(np.cos(np.deg2rad(30.0)))  # strict sit: torso within 30° of vertical
NEAR_RADIUS = 0.5  # m: within this the approach terms saturate at 1


@dataclass
class TaskContext:
    """Per-env episode constants (world frame)."""

    goal: np.ndarray  # (N, 3)
    extents: np.ndarray  # (N, 3) object bounding-box size, m
    corners: np.ndarray  # (N, 8, 3) object-frame bounding-box corners
    top_height: np.ndarray  # (N,) object top surface height above the floor, m
    was_lifted: np.ndarray | None = (
        None  # (N,) bool: the movable object was lifted earlier this episode (None: never)
    )
    seat_box: np.ndarray | None = None  # (N, 2, 3) object-frame [min, max] of the seat (sit; None: not known)
    hand_lifted: np.ndarray | None = (
        None  # (N,) bool: the object was lifted >= 0.1 m with a hand on it (strict carry)
    )

    def lifted_before(self, n: int) -> np.ndarray:
        """(N,) bool ``was_lifted`` (all False when the context carries no episode history)."""
        return np.zeros(n, bool) if self.was_lifted is None else np.asarray(self.was_lifted, bool)


def approach_speed_reward(
    pos_xy: np.ndarray,
    vel_xy: np.ndarray,
    target_xy: np.ndarray,
    near_radius: float = NEAR_RADIUS,
    lateral: bool = False,
) -> np.ndarray:
    """exp(-2 (1.5 - v·dir)²), 0 when moving away, 1 within ``near_radius`` m (TokenHSI: 0.5). ``lateral``: the
    error is the whole velocity's, exp(-2 ‖1.5 dir − v‖²), so a heading off the direction costs too."""
    delta = target_xy - pos_xy
    dist = np.linalg.norm(delta, axis=-1)
    direction = delta / np.maximum(dist, 1e-6)[:, None]
    speed = (direction * vel_xy).sum(-1)
    if lateral:
        r = np.exp(-2.0 * ((TARGET_SPEED * direction - vel_xy) ** 2).sum(-1))
    else:
        r = np.exp(-2.0 * (TARGET_SPEED - speed) ** 2)
    r = np.where(speed <= 0.0, 0.0, r)
    return np.where(dist < near_radius, 1.0, r)


def object_obs(state: BatchState, ctx: TaskContext, with_velocity: bool) -> list[np.ndarray]:
    """Object pose (pos 3, rot 6D 6[, linvel 3, angvel 3]), size 3 and bbox corners 24, heading frame."""
    n = state.n
    h_inv = state.heading_inv
    root = state.body_pos[:, 0]
    r_obj = state.obj_rotmat
    corners_w = np.einsum("nij,nkj->nki", r_obj, ctx.corners) + state.obj_pos[:, None]
    parts = [to_heading(h_inv, state.obj_pos - root), matrix_to_rot6d(h_inv @ r_obj)]
    if with_velocity:
        parts += [to_heading(h_inv, state.obj_linvel), to_heading(h_inv, state.obj_angvel)]
    parts += [ctx.extents, to_heading(h_inv, corners_w - root[:, None]).reshape(n, -1)]
    return parts


def goal_obs(state: BatchState, ctx: TaskContext) -> np.ndarray:
    return to_heading(state.heading_inv, ctx.goal - state.body_pos[:, 0])


def resolve_reward_weights(
    defaults: dict[str, float], overrides: dict[str, float] | None, where: str = "reward_weights"
) -> dict[str, float]:
    """The task's term weights with ``overrides`` applied (unnamed terms keep their default), normalised to sum 1
    so that r_G stays in [0, 1]. Unknown term names or negative/all-zero weights raise a ``ValueError`` naming them."""
    if not overrides:
        return dict(defaults)
    unknown = sorted(set(overrides) - set(defaults))
    if unknown:
        raise ValueError(
            f"{where}: unknown reward term(s) {unknown}; this task's terms are {sorted(defaults)}"
        )
    merged = {**defaults, **{k: float(v) for k, v in overrides.items()}}
    if any(v < 0 for v in merged.values()) or sum(merged.values()) <= 0:
        raise ValueError(f"{where}: weights must be >= 0 with a positive sum, got {merged}")
    total = sum(merged.values())
    return {k: v / total for k, v in merged.items()}


class Task(ABC):
    """One HOI task. ``reward`` returns the task reward r_G in [0, 1] (the weighted sum of its terms, each in
    [0, 1]) and the named terms; ``reward_weights`` are the default weights (sum 1), overridable per call."""

    name: str
    fixed_object: bool  # static object (sit/climb) or free body (carry)
    text: str
    task_obs_dim: int
    reward_weights: dict[str, float]
    object_families: ClassVar[tuple[str, ...]] = ()
    """objects-library families this task's episodes draw (none of them in the library: every object)"""
    scene_defaults: ClassVar[dict[str, Any]] = {}
    """``TaskConfig`` fields of this task's paper scene (docs/paper.md#randomisation), over the generic defaults"""
    default_curriculum: ClassVar[tuple[dict[str, Any], ...]] = (
        {"name": "full", "until_samples": 10**12, "w_goal": 0.5, "w_style": 0.5, "rsi_prob": 0.1},
    )
    """``CurriculumStage`` fields of the default training curriculum, easy → the paper's ranges"""

    @abstractmethod
    def sample_goal(
        self,
        cfg: TaskConfig,
        obj: SceneObject,
        object_pos: np.ndarray,
        object_yaw: float,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """(3,) world goal of one episode (pelvis target or object destination) for ``obj`` placed at ``object_pos``
        (object centre, m) turned by ``object_yaw`` (rad); may draw from ``rng`` (the layout's stream)."""

    @abstractmethod
    def fallback_object(self, k: int, rng: np.random.Generator) -> SceneObject:
        """The ``k``-th built-in object (tests, quick RL starts without an ``objects`` artifact), drawn from ``rng``."""

    def clip_start_goal(self, cfg: TaskConfig, start: Any, goal: np.ndarray, to_layout: Any) -> np.ndarray:
        """(3,) goal of an episode started from a clip frame (object-aware RSI ``start``); ``to_layout(xy)`` maps a
        clip-frame xy offset from the object into the layout. Default: the sampled ``goal`` unchanged."""
        return goal

    def held_out_reference(self, sim: SimConfig) -> tuple[list[np.ndarray], str]:
        """AMP transition features of reference clips no training run of this task uses (the naturalness judge's
        positives) and a one-line description. Default: DeepMimic walk only."""
        from padhoi.sim.reference import ReferenceMotion

        walk = ReferenceMotion.from_deepmimic(("walk",), sim=sim)
        return [walk.amp_features(0)], "DeepMimic walk"

    def posture_figures(self, records: list[EpisodeRecord]) -> dict[str, float]:
        """Task-specific posture figures of evaluated episodes (e.g. sit: seated hip/knee angles); default none."""
        return {}

    @abstractmethod
    def task_obs(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        """(N, task_obs_dim) float32."""

    @abstractmethod
    def reward_terms(self, state: BatchState, ctx: TaskContext) -> dict[str, np.ndarray]:
        """The named (N,) reward terms, each in [0, 1] (keys = ``reward_weights``)."""

    def reward(
        self, state: BatchState, ctx: TaskContext, weights: dict[str, float] | None = None
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(N,) task reward = Σ w_k term_k and the dict of (N,) terms; ``weights`` = overrides of some
        ``reward_weights`` (e.g. a curriculum stage's, ``TaskConfig.reward_weights``), renormalised to sum 1."""
        terms = self.reward_terms(state, ctx)
        w = resolve_reward_weights(self.reward_weights, weights)
        return sum(w[k] * v for k, v in terms.items()), terms

    @abstractmethod
    def success(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        """(N,) bool success at this frame."""

    strict_hold_frames: int = 30  # frames the strict condition must hold in a row (30 = 1 s at 30 Hz)
    strict_until_end: bool = (
        False  # the run must also last to the episode's last frame (carry: released at the end)
    )

    @abstractmethod
    def strict_condition(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        """(N,) bool: this frame satisfies the task's strict success posture (module docs of each task); strict
        success = held ``strict_hold_frames`` frames in a row (to the end with ``strict_until_end``), no fall."""

    def hand_lift(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        """(N,) bool: a hand lifts the movable object this frame (strict carry; never for fixed-object tasks)."""
        return np.zeros(state.n, bool)

    def drop_and_lift(
        self, state: BatchState, ctx: TaskContext, was_lifted: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(N,) bool pair: ``dropped`` = an object lifted earlier in the episode (``was_lifted``) is back on the floor
        away from the goal, i.e. the task failed (``TaskConfig.terminate_on_drop``); ``lifted`` = the movable object
        is off the floor this frame. Both never for fixed-object tasks."""
        none = np.zeros(len(state.obj_pos), bool)
        return none, none.copy()


def torso_tilt_cos(state: BatchState) -> np.ndarray:
    """(N,) cosine of the torso body's tilt from vertical (1 = upright)."""
    return state.body_rotmat[:, 1, 2, 2]


def feet_height(state: BatchState) -> np.ndarray:
    """(N, 2) height of the [right, left] foot body origins above the floor, m."""
    from padhoi.body.constants import HUMANOID_FOOT_BODIES

    return state.body_pos[:, list(HUMANOID_FOOT_BODIES), 2]


def in_object_frame(state: BatchState, points: np.ndarray) -> np.ndarray:
    """(N, 3) world points -> the object's frame (centre origin, object axes)."""
    return np.einsum("nji,nj->ni", state.obj_rotmat, points - state.obj_pos)


def approach_curriculum(
    first: str,
    near: tuple[float, float],
    mid: tuple[float, float],
    first_weights: tuple[float, float] = (0.7, 0.3),
    first_rsi: float = 0.5,
    first_face: float = 0.8,
) -> tuple[dict[str, Any], ...]:
    """The three-stage default curriculum (``CurriculumStage`` fields): close starts (``near`` m, RSI, mostly facing
    the object) to 2M samples, ``mid`` starts to 6M, then the paper's ranges with equal goal / style weights."""
    return (
        {
            "name": first,
            "until_samples": 2_000_000,
            "w_goal": first_weights[0],
            "w_style": first_weights[1],
            "rsi_prob": first_rsi,
            "start_distance": near,
            "face_object_prob": first_face,
        },
        {
            "name": "mid",
            "until_samples": 6_000_000,
            "w_goal": 0.6,
            "w_style": 0.4,
            "rsi_prob": 0.3,
            "start_distance": mid,
            "face_object_prob": 0.5,
        },
        {"name": "full", "until_samples": 10**12, "w_goal": 0.5, "w_style": 0.5, "rsi_prob": 0.1},
    )


class StaticObjectTask(Task):
    """Tasks on a fixed object (sit, climb): the object's pose/size and the pelvis goal as task obs."""

    fixed_object = True
    task_obs_dim = 3 + 6 + 3 + 24 + 3

    def task_obs(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        return np.concatenate([*object_obs(state, ctx, with_velocity=False), goal_obs(state, ctx)], 1).astype(
            np.float32
        )
