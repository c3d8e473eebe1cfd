"""sit: approach a chair and sit on it. r = 0.7 exp(-10 d²) + 0.3 approach speed (TokenHSI).

A third term, ``seated`` (default weight 0, so the paper's reward is unchanged; a curriculum stage turns it on
with ``reward_weights``), pays the posture of a person sitting: ``exp(-10 d²) · upright · feet``, with
``upright`` = 1 for a torso within 30° of vertical falling linearly to 0 at 60°, and ``feet`` = the mean over the
two feet of ``1 − (foot height − ankle height) / 0.1 m`` (clipped to [0, 1]). Measured on the first experts: the
paper's terms alone were maximised by falling backwards onto the seat, pelvis on its front edge, legs straight and
the torso lying on the backrest.

A fifth, ``front`` (default weight 0), pays walking a route around the chair to its front (:meth:`SitTask.front_approach`):
measured, the experts reached the seat from behind-the-chair starts but rarely from the paper's any-direction starts.
A sixth, ``near`` (default weight 0), is a far-field pull to the same route (:meth:`SitTask.route_proximity`):
measured at 68.7M samples, from the paper's 1–3 m starts the expert mostly stood still (mean pelvis speed
0.1 m/s), where ``pos`` is flat zero and the approach-speed terms are nearly flat at zero speed.

Strict success (the headline figure, :meth:`SitTask.strict_condition`): the pelvis over the seat surface (inside
the seat's footprint grown by ``SEAT_MARGIN_M``, at most ``SEAT_PELVIS_MAX_M`` above it), the torso tilted < 30°,
both feet on the floor (foot origin within ``FOOT_DOWN_TOLERANCE`` of its standing height), held ≥ 1 s, no fall.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from padhoi.body.constants import HUMANOID_ANKLE_HEIGHT as ANKLE_HEIGHT
from padhoi.geometry.rotations import quat_rotate, yaw_quat
from padhoi.sim.observations import BatchState
from padhoi.sim.scene import SEAT_PELVIS_CLEARANCE, SceneObject
from padhoi.sim.tasks.base import (
    FOOT_DOWN_TOLERANCE,
    MAX_TORSO_TILT_COS,
    StaticObjectTask,
    TaskContext,
    approach_curriculum,
    approach_speed_reward,
    feet_height,
    in_object_frame,
    torso_tilt_cos,
)

if TYPE_CHECKING:
    from padhoi.sim.configuration_sim import SimConfig, TaskConfig
    from padhoi.sim.episode import EpisodeRecord

SIT_SUCCESS_RADIUS = 0.25  # m, pelvis to seat target (3D)
SEAT_MARGIN_M = (
    0.05  # m: the pelvis may be this far outside the seat's footprint (its sphere still rests on the seat)
)
SEAT_PELVIS_MAX_M = 0.25  # m: pelvis origin at most this far above the seat surface (and not below it)
UPRIGHT_ZERO_COS = float(np.cos(np.deg2rad(60.0)))  # the seated term's upright factor is 0 from 60° of tilt
FACING_RADIUS_M = 0.8  # m (xy, pelvis to seat target): the facing term is active this close
FRONT_STANDOFF_M = 0.35  # m: the front term's approach point lies this far in front of the seat's front edge


@dataclass
class SeatRoute:
    """The route to a chair's front (:meth:`SitTask.route_point`), per env."""

    point: np.ndarray  # (N, 3) world: where the route leads next
    in_front: np.ndarray  # (N,) bool: the pelvis is in front of the seat
    pelvis_local: np.ndarray  # (N, 3) the pelvis in the object frame


class SitTask(StaticObjectTask):
    name = "sit"
    text = "A person approaches and sits on a chair."
    reward_weights = {
        "pos": 0.7,
        "vel": 0.3,
        "seated": 0.0,
        "facing": 0.0,
        "strict": 0.0,
        "front": 0.0,
        "near": 0.0,
    }
    object_families = ("chair",)
    scene_defaults = {"episode_frames": 200, "start_distance": (1.0, 3.0)}
    default_curriculum = approach_curriculum("approach_sit", near=(0.6, 1.2), mid=(1.0, 2.0))

    def sample_goal(
        self,
        cfg: TaskConfig,
        obj: SceneObject,
        object_pos: np.ndarray,
        object_yaw: float,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """The seated pelvis: ``SEAT_PELVIS_CLEARANCE`` above the seat surface's centre (world)."""
        return (
            object_pos
            + quat_rotate(yaw_quat(np.array(object_yaw)), obj.seat_point())
            + np.array([0, 0, SEAT_PELVIS_CLEARANCE])
        )

    def fallback_object(self, k: int, rng: np.random.Generator) -> SceneObject:
        """A four-legged chair, seat 0.42–0.5 m wide / deep / high, backrest 0.35–0.5 m, looking along +X."""
        w, dpt = rng.uniform(0.42, 0.5), rng.uniform(0.42, 0.5)
        seat_h, back_h, th, leg = rng.uniform(0.42, 0.5), rng.uniform(0.35, 0.5), 0.05, 0.04
        total_h = seat_h + back_h
        z0 = -total_h / 2  # object frame: origin at the AABB centre
        box = lambda c, h: {"type": "box", "center": c, "half_extents": h, "quat": [1, 0, 0, 0]}  # noqa: E731
        prims = [
            box([0, 0, z0 + seat_h - th / 2], [dpt / 2, w / 2, th / 2]),
            box([-dpt / 2 + leg / 2, 0, z0 + seat_h + back_h / 2], [leg / 2, w / 2, back_h / 2]),
        ]
        lh = (seat_h - th) / 2
        for sx in (-1, 1):
            for sy in (-1, 1):
                prims.append(
                    box([sx * (dpt / 2 - leg / 2), sy * (w / 2 - leg / 2), z0 + lh], [leg / 2, leg / 2, lh])
                )
        return SceneObject(f"fallback_chair_{k}", "chair", prims, np.array([dpt, w, total_h]), 6.0, 0.8)

    def held_out_reference(self, sim: SimConfig) -> tuple[list[np.ndarray], str]:
        """DeepMimic walk + the authored sit_down / stand_up clips on the 8 fallback chairs (other chairs than a
        training run's: the same recipe, so not independent)."""
        from padhoi.sim.authored import AuthoredReference
        from padhoi.sim.tasks import fallback_objects

        clips, _ = super().held_out_reference(sim)
        ref = AuthoredReference(fallback_objects("sit"), sim=sim)
        return clips + [
            ref.motion.amp_features(i) for i in range(len(ref.motion.clips))
        ], "DeepMimic walk + authored sit_down/stand_up on the 8 fallback chairs"

    def posture_figures(self, records: list[EpisodeRecord]) -> dict[str, float]:
        """Seated posture over the frames with the pelvis within ``SIT_SUCCESS_RADIUS`` of the seat target
        (``padhoi.metrics.posture.posture_summary``, frame-weighted means); ``seated_frames`` = their count."""
        from padhoi.metrics.posture import posture_summary

        rows = []
        for r in records:
            near = np.linalg.norm(r.body_pos[:, 0] - r.goal, axis=-1) < SIT_SUCCESS_RADIUS
            if near.any():
                rows.append(
                    posture_summary(r.body_pos, r.body_quat, r.fps, near, r.goal[2] - SEAT_PELVIS_CLEARANCE)
                )
        n = sum(x["frames"] for x in rows)
        out = {"seated_frames": float(n)}
        for k in ("hip_deg", "knee_deg", "torso_tilt_deg", "pelvis_above_m"):
            out[f"seated_{k}"] = float(sum(x[k] * x["frames"] for x in rows) / n) if n else float("nan")
        return out

    def reward_terms(self, state: BatchState, ctx: TaskContext) -> dict[str, np.ndarray]:
        root = state.body_pos[:, 0]
        d2 = ((ctx.goal - root) ** 2).sum(-1)
        pos = np.exp(-10.0 * d2)
        vel = approach_speed_reward(root[:, :2], state.body_linvel[:, 0, :2], ctx.goal[:, :2])
        upright = np.clip(
            (torso_tilt_cos(state) - UPRIGHT_ZERO_COS) / (MAX_TORSO_TILT_COS - UPRIGHT_ZERO_COS), 0.0, 1.0
        )
        feet = np.clip(1.0 - (feet_height(state) - ANKLE_HEIGHT) / 0.1, 0.0, 1.0).mean(-1)
        # facing: within FACING_RADIUS_M of the seat the pelvis heading agrees with the chair's (its +X: a seated person
        # looks along it), i.e. the person has turned its back to the chair, as the authored sit_down clip starts
        chair_fwd = state.obj_rotmat[:, :2, 0]
        heading = state.body_rotmat[:, 0, :2, 0]
        norms = np.linalg.norm(chair_fwd, axis=-1) * np.linalg.norm(heading, axis=-1)
        cos = (chair_fwd * heading).sum(-1) / np.maximum(norms, 1e-9)
        near = ((ctx.goal[:, :2] - root[:, :2]) ** 2).sum(-1) < FACING_RADIUS_M**2
        facing = np.where(near, np.clip(cos, 0.0, 1.0), 0.0)
        strict = self.strict_condition(state, ctx).astype(
            np.float64
        )  # this frame counts toward strict success
        route = self.route_point(state, ctx)  # shared by the two route terms (computed once per step)
        front = self.front_approach(state, ctx, route)
        return {
            "pos": pos,
            "vel": vel,
            "seated": pos * upright * feet,
            "facing": facing,
            "strict": strict,
            "front": front,
            "near": self.route_proximity(state, ctx, route),
        }

    def route_point(self, state: BatchState, ctx: TaskContext) -> SeatRoute | None:
        """Where the route around the chair to its front leads next (:meth:`front_approach`), whether the pelvis is
        already in front of the seat (object-frame x past the seat's front edge, y within the seat's half width +
        0.3 m) and the pelvis in the object frame; None without ``ctx.seat_box``."""
        if ctx.seat_box is None:
            return None
        lo, hi = ctx.seat_box[:, 0], ctx.seat_box[:, 1]
        cy, half_w = (lo[:, 1] + hi[:, 1]) / 2, (hi[:, 1] - lo[:, 1]) / 2
        p = in_object_frame(state, state.body_pos[:, 0])
        dy = p[:, 1] - cy
        in_front = (p[:, 0] > hi[:, 0]) & (np.abs(dy) < half_w + 0.3)
        side = np.where(dy >= 0.0, 1.0, -1.0)
        lateral = np.where(p[:, 0] <= hi[:, 0], side * (half_w + 0.5), 0.0)
        local = np.stack([hi[:, 0] + FRONT_STANDOFF_M, cy + lateral, np.zeros(state.n)], -1)
        return SeatRoute(np.einsum("nij,nj->ni", state.obj_rotmat, local) + state.obj_pos, in_front, p)

    def route_proximity(
        self, state: BatchState, ctx: TaskContext, route: SeatRoute | None = None
    ) -> np.ndarray:
        """(N,) the ``near`` term: ``exp(−0.5 d²)`` of the pelvis's xy distance ``d`` (m) to the route point
        (:meth:`route_point`) — a far-field pull (0.14 at 2 m, 0.61 at 1 m) where ``pos`` (``exp(−10 d²)``) is
        flat zero; 1 once the pelvis is in front of the seat within ``FRONT_STANDOFF_M`` of its front edge
        (where ``pos`` and ``seated`` take over). 0 without ``ctx.seat_box``. ``route``: :meth:`route_point`'s, when
        already computed."""
        route = route or self.route_point(state, ctx)
        if route is None:
            return np.zeros(state.n)
        d2 = ((route.point[:, :2] - state.body_pos[:, 0, :2]) ** 2).sum(-1)
        close = route.in_front & (route.pelvis_local[:, 0] < ctx.seat_box[:, 1, 0] + FRONT_STANDOFF_M)
        return np.where(close, 1.0, np.exp(-0.5 * d2))

    def front_approach(
        self, state: BatchState, ctx: TaskContext, route: SeatRoute | None = None
    ) -> np.ndarray:
        """(N,) the ``front`` term: approach speed along a route around the chair to its front, 1 once the pelvis is
        in front of the seat (object-frame x past the seat's front edge, y within the seat's half width + 0.3 m).

        Route (object frame, +X = where the seat faces): level with or behind the seat's front edge, head for the
        point ``FRONT_STANDOFF_M`` in front of it and ``half width + 0.5 m`` out to the side the pelvis is on
        (clear of the chair's footprint); past the front edge, for the point ``FRONT_STANDOFF_M`` in front of the
        seat's centre line. The ``vel`` term heads straight for the seat target, which from behind or beside a chair
        runs into its backrest; this one leads to the side a person sits down from. 0 without ``ctx.seat_box``."""
        route = route or self.route_point(state, ctx)
        if route is None:
            return np.zeros(state.n)
        root = state.body_pos[:, 0]
        point, in_front = route.point, route.in_front
        # the whole velocity counts (lateral=True): the route differs from the straight line by a few tens of degrees
        speed = approach_speed_reward(
            root[:, :2], state.body_linvel[:, 0, :2], point[:, :2], near_radius=0.2, lateral=True
        )
        return np.where(in_front, 1.0, speed)

    def success(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        return ((ctx.goal - state.body_pos[:, 0]) ** 2).sum(-1) < SIT_SUCCESS_RADIUS**2

    def strict_parts(self, state: BatchState, ctx: TaskContext) -> dict[str, np.ndarray]:
        """The four (N,) bool conditions of the strict seated posture (module docstring): ``over`` the seat's
        footprint, pelvis ``height`` above the seat surface, ``upright`` torso, both ``feet`` down; needs
        ``ctx.seat_box`` (all False without it)."""
        if ctx.seat_box is None:
            none = np.zeros(state.n, bool)
            return {"over": none, "height": none, "upright": none, "feet": none}
        p = in_object_frame(state, state.body_pos[:, 0])
        lo, hi = ctx.seat_box[:, 0], ctx.seat_box[:, 1]
        return {
            "over": ((p[:, :2] >= lo[:, :2] - SEAT_MARGIN_M) & (p[:, :2] <= hi[:, :2] + SEAT_MARGIN_M)).all(
                -1
            ),
            "height": (p[:, 2] >= hi[:, 2]) & (p[:, 2] <= hi[:, 2] + SEAT_PELVIS_MAX_M),
            "upright": torso_tilt_cos(state) > MAX_TORSO_TILT_COS,
            "feet": (feet_height(state) < ANKLE_HEIGHT + FOOT_DOWN_TOLERANCE).all(-1),
        }

    def strict_condition(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        """Seated like a person: all four ``strict_parts``."""
        parts = self.strict_parts(state, ctx)
        return parts["over"] & parts["height"] & parts["upright"] & parts["feet"]
