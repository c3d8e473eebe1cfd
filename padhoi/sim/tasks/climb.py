"""climb: climb onto a platform/table. r = 0.2 speed + 0.5 pos + 0.3 exp(-50 foot-height err²).

pos = 0.5 exp(-10 d²) + 0.5 exp(-2 d²) on the 3D pelvis-to-target distance d: TokenHSI's
``exp(-10 d²)`` alone is ≈ 0.002 with no slope for a humanoid standing at the edge of a 1.5 m
platform (d ≈ 0.8 m); the wide half keeps a gradient there (as carry's hand term does).

Two gates close a reward hack the paper's terms leave open at small scale (measured: a policy sat on
the platform edge with raised feet, pelvis 0.3–0.5 m above the floor, and collected ≈ 0.5 per frame):
the foot term counts only while the legs are under the pelvis (``upright``: pelvis ≥ 0.6 m above the
feet for the full term, linear from 0.3 m), and the speed term saturates at 1 near the target only
once the pelvis is at least ``ON_TOP_PELVIS`` above the top surface (else it pays approach speed).

Strict success (the headline figure, :meth:`ClimbTask.strict_condition`): both feet on the top surface (inside the
object's footprint, foot origin within ``FOOT_DOWN_TOLERANCE`` of its standing height on the top), standing (pelvis
≥ ``STRICT_STANDING_PELVIS`` = 0.7 m above the top), held ≥ 1 s, no fall.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from padhoi.body.constants import HUMANOID_ANKLE_HEIGHT as ANKLE_HEIGHT
from padhoi.body.constants import HUMANOID_FOOT_BODIES, HUMANOID_STANDING_PELVIS_HEIGHT
from padhoi.sim.observations import BatchState
from padhoi.sim.scene import SceneObject, box_object
from padhoi.sim.tasks.base import (
    FOOT_DOWN_TOLERANCE,
    NEAR_RADIUS,
    StaticObjectTask,
    TaskContext,
    approach_curriculum,
    approach_speed_reward,
    in_object_frame,
)

if TYPE_CHECKING:
    from padhoi.sim.configuration_sim import SimConfig, TaskConfig

FOOT_TERM_RADIUS = 1.0  # m (xy): foot-height term active this close to the target
CLIMB_SUCCESS_RADIUS = 0.25  # m, pelvis to standing target (3D)
UPRIGHT_LEGS = (
    0.3,
    0.6,
)  # m, pelvis height above the mean foot height: foot term gated from 0 to 1 over this range
ON_TOP_PELVIS = 0.6  # m, pelvis above the top surface: standing on it (speed term saturates near the target)
STRICT_STANDING_PELVIS = 0.7  # m, strict success: pelvis at least this far above the top surface


class ClimbTask(StaticObjectTask):
    name = "climb"
    text = "A person climbs onto a platform."
    reward_weights = {"vel": 0.2, "pos": 0.5, "foot": 0.3}
    object_families = ("platform", "table")
    scene_defaults = {"episode_frames": 200, "start_distance": (1.0, 3.0)}
    default_curriculum = approach_curriculum("approach_climb", near=(0.6, 1.2), mid=(1.0, 2.0))

    def sample_goal(
        self,
        cfg: TaskConfig,
        obj: SceneObject,
        object_pos: np.ndarray,
        object_yaw: float,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """The standing pelvis on the top surface, above the object's centre."""
        return np.array([object_pos[0], object_pos[1], obj.top_height() + HUMANOID_STANDING_PELVIS_HEIGHT])

    def fallback_object(self, k: int, rng: np.random.Generator) -> SceneObject:
        """A 1.0 × 1.0 m platform, 0.2–0.45 m high, 50 kg."""
        h = rng.uniform(0.2, 0.45)
        return box_object(
            (1.0, 1.0, h), mass_kg=50.0, friction=0.9, object_id=f"fallback_platform_{k}", family="platform"
        )

    def held_out_reference(self, sim: SimConfig) -> tuple[list[np.ndarray], str]:
        """DeepMimic walk + the IK'd climbing mocap segments on the fallback platforms (the same mocap as
        ``climb_demo:all`` on other platforms: not independent either)."""
        from padhoi.sim.climb_reference import ClimbMocapReference
        from padhoi.sim.tasks import fallback_objects

        clips, _ = super().held_out_reference(sim)
        ref = ClimbMocapReference(fallback_objects("climb"), sim)
        return clips + [
            ref.motion.amp_features(i) for i in range(len(ref.motion.clips))
        ], "DeepMimic walk + IK'd climbing mocap segments on the fallback platforms"

    @staticmethod
    def _feet_z(state: BatchState) -> np.ndarray:
        """(N,) mean height of the two foot bodies, m."""
        return state.body_pos[:, list(HUMANOID_FOOT_BODIES), 2].mean(-1)

    @staticmethod
    def _foot_err(feet_z: np.ndarray, ctx: TaskContext) -> np.ndarray:
        """(N,) mean foot height minus its standing height on the top surface, m."""
        return feet_z - (ctx.top_height + ANKLE_HEIGHT)

    def reward_terms(self, state: BatchState, ctx: TaskContext) -> dict[str, np.ndarray]:
        root = state.body_pos[:, 0]
        d2 = ((ctx.goal - root) ** 2).sum(-1)
        dxy2 = ((ctx.goal[:, :2] - root[:, :2]) ** 2).sum(-1)
        on_top = root[:, 2] > ctx.top_height + ON_TOP_PELVIS
        speed = approach_speed_reward(
            root[:, :2], state.body_linvel[:, 0, :2], ctx.goal[:, :2], near_radius=0.0
        )
        vel = np.where(on_top & (dxy2 < NEAR_RADIUS**2), 1.0, speed)  # saturates near the target only on top
        pos = 0.5 * np.exp(-10.0 * d2) + 0.5 * np.exp(-2.0 * d2)
        feet_z = self._feet_z(state)
        # legs under the pelvis: pelvis height above the feet, gated over UPRIGHT_LEGS
        upright = np.clip(
            (root[:, 2] - feet_z - UPRIGHT_LEGS[0]) / (UPRIGHT_LEGS[1] - UPRIGHT_LEGS[0]), 0.0, 1.0
        )
        foot = np.where(
            dxy2 < FOOT_TERM_RADIUS**2, upright * np.exp(-50.0 * self._foot_err(feet_z, ctx) ** 2), 0.0
        )
        return {"vel": vel, "pos": pos, "foot": foot}

    def success(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        d2 = ((ctx.goal - state.body_pos[:, 0]) ** 2).sum(-1)
        return (d2 < CLIMB_SUCCESS_RADIUS**2) & (self._foot_err(self._feet_z(state), ctx) > -0.05)

    def strict_condition(self, state: BatchState, ctx: TaskContext) -> np.ndarray:
        """Standing on the top (module docstring)."""
        feet = state.body_pos[:, list(HUMANOID_FOOT_BODIES)]  # (N, 2, 3)
        local = np.stack([in_object_frame(state, feet[:, f]) for f in range(2)], 1)
        inside = (np.abs(local[..., :2]) <= ctx.extents[:, None, :2] / 2).all(-1)
        err = feet[..., 2] - (ctx.top_height + ANKLE_HEIGHT)[:, None]
        on_top = inside & (err > -FOOT_DOWN_TOLERANCE) & (err < FOOT_DOWN_TOLERANCE)
        standing = state.body_pos[:, 0, 2] >= ctx.top_height + STRICT_STANDING_PELVIS
        return on_top.all(-1) & standing
