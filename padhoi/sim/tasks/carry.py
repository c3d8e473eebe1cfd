"""carry: walk to the box, grip it by two opposite side faces, lift it, carry it to the goal, put it down.

TokenHSI-style staged reward (docs/paper.md#task-rewards), every term in [0, 1], weights sum to 1. A stage's terms
saturate at 1 once a later stage is reached, so progress never lowers the reward:

* walk (pelvis → box): ``exp(-0.5 d²)`` and the approach-speed term; 1 within 0.5 m or once lifted.
* hands: each hand (body origin) to a target on one of the box's two side faces that face the
  humanoid's left/right, ``0.5 exp(-5 d²) + 0.5 exp(-d²)`` averaged over hands (TokenHSI's
  ``exp(-5 d²)`` alone is ≈ 0.01 with a gradient of ≈ 0.1 /m for a standing humanoid, whose hands are
  ≈ 0.9 m from the faces of a box on the floor; the wide half keeps a slope there), plus a grip term
  = the fraction of hands touching the box (simulator contacts); active within 0.7 m (or lifted).
* lift: the box's **bottom clearance** (lowest bbox corner above the floor) / 0.2 m, clipped to
  [0, 1]: 0 at rest, linear in height, 1 at ``h/2 + 0.2`` m for an upright box; tipping the box onto
  an edge does not count (its lowest corner stays on the floor).
* carry (box → goal, only while lifted): ``0.5 exp(-10 d²) + 0.5 exp(-d²)`` on the xy distance (TokenHSI's
  ``exp(-10 d²)`` alone is ≈ 0.03 with no slope for a box held 0.6 m from the goal, ≈ 0 beyond 1 m: a held box
  had no pull towards a goal 1.5–3 m away) and the approach speed.
* put down (box within 0.3 m of the goal in xy, carried there: lifted earlier in the episode — ``TaskContext.was_lifted``;
  the same holds for the "at the goal" saturation of the other terms and for success, so pushing the box along the
  floor into the goal earns neither): ``0.5 (1 − c / 0.2) + 0.5 (1 − c / 1.0)`` on the bottom clearance
  c (each half clipped to [0, 1]), i.e. 1 once the box rests again. The paper's ``1 − lift`` alone (the first half)
  is 0 for a box held at the chest (c ≈ 0.6 m, measured on held-start episodes that carried the box over the goal and
  never lowered it): no slope until the box is within 0.2 m of the floor; the wide half pays each decimetre lowered.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from padhoi.body.constants import HUMANOID_BODY_INDEX
from padhoi.geometry.rotations import as_matrix, heading_angle
from padhoi.sim.observations import BatchState
from padhoi.sim.scene import SceneObject, box_object
from padhoi.sim.tasks.base import (
    Task,
    TaskContext,
    approach_curriculum,
    approach_speed_reward,
    goal_obs,
    object_obs,
    torso_tilt_cos,
)

if TYPE_CHECKING:
    from padhoi.sim.configuration_sim import SimConfig, TaskConfig

# weights of the terms (sum 1)
CARRY_WEIGHTS: dict[str, float] = {
    "walk_pos": 0.1,
    "walk_vel": 0.1,
    "hands": 0.2,
    "grip": 0.1,
    "lift": 0.2,
    "carry_pos": 0.1,
    "carry_vel": 0.05,
    "put_down": 0.15,
}
LIFT_CLEARANCE = 0.2  # m: bottom clearance at which the lift term saturates (centre at h/2 + 0.2 m)
LIFTED_CLEARANCE = 0.03  # m: the box counts as lifted (carry stage) above this bottom clearance
NEAR_BOX_RADIUS = 0.5  # m (xy, pelvis to box centre): walk terms saturate
HANDS_RADIUS = (
    0.7  # m (xy): hand terms active when the pelvis is this close to the box (or the box is lifted)
)
HAND_FACE_OFFSET = (
    0.045  # m: hand body origin (wrist) outside the face = palm half thickness + its inward shift
)
GOAL_RADIUS = 0.2  # m (xy): success radius
PUT_DOWN_RADIUS = 0.3  # m (xy): put-down term active within this distance of the goal
PUT_DOWN_SLOPE_HEIGHT = 1.0  # m: bottom clearance from which the wide half of the put-down term starts paying
REST_TOLERANCE = 0.05  # m: box counts as put down when its centre is within this of the goal height
DROPPED_CLEARANCE = 0.01  # m: a once-lifted box whose lowest corner is this close to the floor is back down
LEFT_HAND, RIGHT_HAND = HUMANOID_BODY_INDEX["left_hand"], HUMANOID_BODY_INDEX["right_hand"]
STRICT_LIFT_M = (
    0.1  # m: strict success needs the box's lowest corner this far off the floor with a hand on it
)
STRICT_REST_SPEED = 0.2  # m/s: the box counts as resting below this speed
STRICT_UPRIGHT_COS = float(np.cos(np.deg2rad(45.0)))  # the person stands (torso within 45° of vertical) ...
STRICT_UPRIGHT_PELVIS = 0.7  # m: ... with the pelvis at least this high


def box_bottom_clearance(obj_pos: np.ndarray, obj_rot: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """(N,) height of the lowest bounding-box corner above the floor, m (0 when resting); ``obj_rot`` (N, 4) wxyz
    quats or (N, 3, 3) matrices."""
    world_z = np.einsum("nj,nkj->nk", as_matrix(obj_rot)[:, 2], corners) + obj_pos[:, 2:3]
    return world_z.min(-1)


def side_face_targets(
    root_rot: np.ndarray,
    obj_pos: np.ndarray,
    obj_rot: np.ndarray,
    extents: np.ndarray,
    offset: float = HAND_FACE_OFFSET,
) -> np.ndarray:
    """(N, 2, 3) world hand targets [left, right]: centres of the two box faces most aligned with the
    humanoid's left/right (heading) axis, pushed ``offset`` m outward along the face normal. Rotations: (N, 4)
    wxyz quats or (N, 3, 3) matrices (pelvis, box)."""
    yaw = heading_angle(root_rot)
    left = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros_like(yaw)], -1)  # (N, 3) heading +Y
    axes = as_matrix(obj_rot)  # columns = box axes in world
    dots = np.einsum("nij,ni->nj", axes, left)  # (N, 3) alignment of each box axis with "left"
    k = np.abs(dots).argmax(-1)
    idx = np.arange(len(k))
    normal = axes[idx, :, k] * np.sign(dots[idx, k])[:, None]  # box axis pointing to the humanoid's left
    reach = (extents[idx, k] / 2 + offset)[:, None]
    return np.stack([obj_pos + reach * normal, obj_pos - reach * normal], 1)


class CarryTask(Task):
    """Strict success (the headline figure): the box was lifted ≥ ``STRICT_LIFT_M`` off the floor with a hand on it
    (``TaskContext.hand_lifted``), rests (speed < ``STRICT_REST_SPEED``) within ``GOAL_RADIUS`` of the goal, no hand
    touches it for the last ≥ 0.5 s of the episode, and the person stands upright at the end, no fall."""

    name = "carry"
    strict_hold_frames = 15
    strict_until_end = True
    fixed_object = False
    text = "A person approaches a box, picks it up, and places it in the designated location."
    task_obs_dim = 3 + 6 + 3 + 3 + 3 + 24 + 3
    reward_weights = CARRY_WEIGHTS
    object_families = ("box",)
    scene_defaults = {"episode_frames": 300, "start_distance": (3.0, 4.0)}
    # starts right at the box (0.5–0.9 m from its centre, always facing it) with a small style weight: the locomotion
    # reference clips hold no bending or lifting, so a strong motion prior fights the pick-up
    default_curriculum = approach_curriculum(
        "approach_lift",
        near=(0.5, 0.9),
        mid=(1.5, 2.5),
        first_weights=(0.8, 0.2),
        first_rsi=0.2,
        first_face=1.0,
    )

    def sample_goal(
        self,
        cfg: TaskConfig,
        obj: SceneObject,
        object_pos: np.ndarray,
        object_yaw: float,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """The box's destination: ``goal_distance`` m from its start in a uniform direction, resting on the floor."""
        rg = rng.uniform(*cfg.goal_distance)
        ag = rng.uniform(-np.pi, np.pi)
        return np.array(
            [object_pos[0] + rg * np.cos(ag), object_pos[1] + rg * np.sin(ag), obj.extents[2] / 2]
        )

    def fallback_object(self, k: int, rng: np.random.Generator) -> SceneObject:
        """A box with edges U[0.3, 0.4] m (paper), density 40–120 kg/m³, friction 0.6–1.0."""
        size = rng.uniform(0.3, 0.4, 3)
        return box_object(
            tuple(size),
            mass_kg=float(np.prod(size) * rng.uniform(40, 120)),
            friction=float(rng.uniform(0.6, 1.0)),
            object_id=f"fallback_box_{k}",
        )

    def clip_start_goal(self, cfg: TaskConfig, start: Any, goal: np.ndarray, to_layout: Any) -> np.ndarray:
        """With ``rsi_clip_goal``: the clip's own put-down spot, placed like the box (same yaw, relative to it)."""
        put_down = getattr(start, "put_down_pos", None)
        if not cfg.rsi_clip_goal or put_down is None:
            return goal
        xy = to_layout(np.asarray(put_down[:2], float) - np.asarray(start.object_state()[0][:2], float))
        return np.array([*xy, goal[2]])

    def held_out_reference(self, sim: SimConfig) -> tuple[list[np.ndarray], str]:
        """DeepMimic walk + the held-out OMOMO clip(s) (humanoid motion only, never trained on; feet put on the
        floor: the lowest foot origin at ankle height)."""
        from padhoi.body.constants import HUMANOID_ANKLE_HEIGHT, HUMANOID_FOOT_BODIES
        from padhoi.motion.configuration_motion import MotionSourceConfig
        from padhoi.motion.loaders import load_source
        from padhoi.sim.reference import HELD_OUT_CLIPS, ReferenceMotion, record_to_qpos, smpl22_to_humanoid15

        clips, _ = super().held_out_reference(sim)
        recs = load_source(MotionSourceConfig(name="omomo_demo", kind="omomo_demo", clips=HELD_OUT_CLIPS))
        raw = ReferenceMotion([smpl22_to_humanoid15(r) for r in recs], sim)
        fixed = []
        for rec, pb in zip(recs, raw.clips, strict=False):
            q = record_to_qpos(smpl22_to_humanoid15(rec), sim)
            q[:, 2] -= pb.body_pos[:, list(HUMANOID_FOOT_BODIES), 2].min() - HUMANOID_ANKLE_HEIGHT
            fixed.append((pb.name, q, pb.fps))
        motion = ReferenceMotion.from_qpos(fixed, sim)
        return (
            clips + [motion.amp_features(i) for i in range(len(motion.clips))],
            f"DeepMimic walk + held-out OMOMO clip(s) {list(HELD_OUT_CLIPS)} (humanoid motion only, never trained on)",
        )

    def task_obs(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        return np.concatenate([*object_obs(state, ctx, with_velocity=True), goal_obs(state, ctx)], 1).astype(
            np.float32
        )

    def reward_terms(self, state: BatchState, ctx: TaskContext) -> dict[str, np.ndarray]:
        root = state.body_pos[:, 0]
        box = state.obj_pos
        clearance = box_bottom_clearance(box, state.obj_rotmat, ctx.corners)
        lift_raw = np.clip(clearance / LIFT_CLEARANCE, 0.0, 1.0)
        lifted = clearance > LIFTED_CLEARANCE
        d_bg2 = ((ctx.goal[:, :2] - box[:, :2]) ** 2).sum(-1)
        # at the goal counts only for a box that was carried there (lifted earlier or now), not pushed along the floor
        at_goal = (d_bg2 < PUT_DOWN_RADIUS**2) & (ctx.lifted_before(len(box)) | lifted)
        done_stage = lifted | at_goal  # walking/gripping no longer the question
        # walk
        d_rb2 = ((box[:, :2] - root[:, :2]) ** 2).sum(-1)
        walk_pos = np.where((d_rb2 < NEAR_BOX_RADIUS**2) | done_stage, 1.0, np.exp(-0.5 * d_rb2))
        walk_vel = np.where(
            done_stage, 1.0, approach_speed_reward(root[:, :2], state.body_linvel[:, 0, :2], box[:, :2])
        )
        # hands on the two side faces
        targets = side_face_targets(state.body_rotmat[:, 0], box, state.obj_rotmat, ctx.extents)
        hands = state.body_pos[:, [LEFT_HAND, RIGHT_HAND]]
        d2 = ((hands - targets) ** 2).sum(-1)
        hand_close = (0.5 * np.exp(-5.0 * d2) + 0.5 * np.exp(-d2)).mean(-1)
        hands_active = (d_rb2 < HANDS_RADIUS**2) | lifted
        hands_r = np.where(hands_active, hand_close, 0.0)
        grip = np.where(hands_active, state.contacts.astype(float).mean(-1), 0.0)
        placed = at_goal & ~lifted
        hands_r = np.where(placed, 1.0, hands_r)
        grip = np.where(placed, 1.0, grip)
        # lift, carry, put down
        lift_r = np.where(at_goal, 1.0, lift_raw)
        carry_pos = np.where(done_stage, 0.5 * np.exp(-10.0 * d_bg2) + 0.5 * np.exp(-d_bg2), 0.0)
        carry_vel = approach_speed_reward(box[:, :2], state.obj_linvel[:, :2], ctx.goal[:, :2])
        carry_vel = np.where(done_stage, carry_vel, 0.0)
        lowered = 0.5 * (1.0 - lift_raw) + 0.5 * (1.0 - np.clip(clearance / PUT_DOWN_SLOPE_HEIGHT, 0.0, 1.0))
        put_down = np.where(at_goal, lowered, 0.0)
        return {
            "walk_pos": walk_pos,
            "walk_vel": walk_vel,
            "hands": hands_r,
            "grip": grip,
            "lift": lift_r,
            "carry_pos": carry_pos,
            "carry_vel": carry_vel,
            "put_down": put_down,
        }

    def drop_and_lift(
        self, state: BatchState, ctx: TaskContext, was_lifted: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Lifted: the box's lowest corner above ``LIFTED_CLEARANCE``. Dropped: once lifted, that corner is back within
        ``DROPPED_CLEARANCE`` of the floor (dropped, or tipped onto an edge) more than ``PUT_DOWN_RADIUS`` (xy) from the goal."""
        clearance = box_bottom_clearance(state.obj_pos, state.obj_rotmat, ctx.corners)
        away = ((ctx.goal[:, :2] - state.obj_pos[:, :2]) ** 2).sum(-1) >= PUT_DOWN_RADIUS**2
        return was_lifted & (clearance < DROPPED_CLEARANCE) & away, clearance > LIFTED_CLEARANCE

    def success(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        """The box rests within ``GOAL_RADIUS`` (xy) of the goal at its height, having been lifted earlier in the
        episode (a box pushed or tipped into the goal along the floor is not a carry)."""
        d_bg2 = ((ctx.goal[:, :2] - state.obj_pos[:, :2]) ** 2).sum(-1)
        return (
            (d_bg2 < GOAL_RADIUS**2)
            & (np.abs(state.obj_pos[:, 2] - ctx.goal[:, 2]) < REST_TOLERANCE)
            & ctx.lifted_before(state.n)
        )

    def strict_condition(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        lifted = np.zeros(state.n, bool) if ctx.hand_lifted is None else np.asarray(ctx.hand_lifted, bool)
        resting = (state.obj_linvel**2).sum(-1) < STRICT_REST_SPEED**2
        released = ~state.contacts.any(-1)
        upright = (torso_tilt_cos(state) > STRICT_UPRIGHT_COS) & (
            state.body_pos[:, 0, 2] >= STRICT_UPRIGHT_PELVIS
        )
        return lifted & self.success(state, ctx) & resting & released & upright

    def hand_lift(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        """(N,) bool: the box's lowest corner is ≥ ``STRICT_LIFT_M`` off the floor while a hand touches it."""
        return (
            box_bottom_clearance(state.obj_pos, state.obj_rotmat, ctx.corners) >= STRICT_LIFT_M
        ) & state.contacts.any(-1)
