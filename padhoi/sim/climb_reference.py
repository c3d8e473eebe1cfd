"""Climb reference motions on the 15-body humanoid from the joints-only climbing mocap (``climb_demo``), by IK.

Pipeline per source clip (``MotionRecord`` with ``joints (T, 24, 3)`` SMPL-24 world positions, Z-up metres, 30 fps):

1. **Scale** and 2. **Segment** (``padhoi.sim.climb_segmentation``: :func:`~padhoi.sim.climb_segmentation.leg_scale`,
   :func:`~padhoi.sim.climb_segmentation.find_climbs`): legs scaled to the humanoid's, climb-ups found between
   standing stances at two support levels.
3. **Platform**, 4. **Clip frame** and 5. **IK** (``padhoi.sim.climb_segment_fit``:
   :func:`~padhoi.sim.climb_segment_fit.choose_platform`, :func:`~padhoi.sim.climb_segment_fit.build_segment`): the
   climb objects' platform closest to the step height, the segment turned and lifted onto it, damped least-squares IK
   on this MJCF, the platform placed under the top-resting feet.

Playback check per segment (``padhoi.sim.climb_playback_check.check_segment``, kinematic in the platform scene):
penetrations, joint-limit use and foot skate. This module loads the records and turns the kept segments into an RSI and
AMP reference (:class:`ClimbMocapReference`).

Units: metres, radians, seconds; quaternions wxyz. Clip names: ``<source clip>#<k>`` for the k-th climb-up found in
that clip (``climb_demo/mocap_climb_seq_0#1``), k counting skipped climbs too.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from padhoi.motion.clip_ref import CLIMB_DEMO, clip_of_kind
from padhoi.sim.climb_playback_check import check_segment
from padhoi.sim.climb_segment_fit import ClimbSegment, build_segment, choose_platform
from padhoi.sim.climb_segmentation import FPS, SegmentRule, find_climbs, leg_scale
from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.humanoid_ik import HumanoidIK
from padhoi.sim.reference import ReferenceMotion
from padhoi.sim.rsi_state import InteractionState, object_clip_start
from padhoi.sim.scene import SceneObject
from padhoi.sim.tasks.climb import ClimbTask
from padhoi.sim.tracking import TrackingClip

CLIMB_FAMILIES: tuple[str, ...] = ClimbTask.object_families


def load_climb_records(clips: Sequence[Any] | None = None) -> list:
    """``MotionRecord``s of ``clips``: records pass through, names (``climb_demo:<clip>``, ``climb_demo/<clip>`` or
    ``<clip>``, ``padhoi.motion.clip_ref.clip_of_kind``) load from the installed ``climb_demo`` source; None: every
    installed clip."""
    from padhoi.motion.configuration_motion import MotionSourceConfig
    from padhoi.motion.loaders import load_source

    if clips is not None and all(not isinstance(c, str) for c in clips):
        return list(clips)
    names = None if clips is None else [clip_of_kind(c, CLIMB_DEMO) for c in clips if isinstance(c, str)]
    recs = load_source(
        MotionSourceConfig(name="climb_demo", kind="climb_demo", clips=tuple(names) if names else None)
    )
    return recs + ([c for c in clips if not isinstance(c, str)] if clips is not None else [])


class ClimbMocapReference:
    """Climb-up segments of joints-only climbing mocap as humanoid qpos on the platforms in ``objects`` (module
    docstring), as an RSI source (``sample_state`` -> :class:`InteractionState` naming the platform, with a tracking
    reference) and AMP reference (``amp_transitions``); same interface as ``padhoi.sim.authored.AuthoredReference``.

    ``clips``: ``MotionRecord``s (skeleton smpl22 with ``joints``) or ``climb_demo`` clip names; None: all installed.
    ``segments[i]`` / ``checks[i]`` / ``tracking[i]`` / ``motion.clips[i]`` describe segment i; ``skipped`` lists the
    climbs found but not kept (too long a transition, or no platform within ``max_height_mismatch_m``)."""

    def __init__(
        self,
        objects: Sequence[SceneObject],
        sim: SimConfig | None = None,
        clips: Sequence[Any] | None = None,
        rule: SegmentRule = SegmentRule(),
        max_height_mismatch_m: float = 0.1,
        ik_iters: int = 4,
    ) -> None:
        platforms = [o for o in objects if o.family in CLIMB_FAMILIES]
        if not platforms:
            raise ValueError(
                f"climb reference needs climb objects (family {list(CLIMB_FAMILIES)}) among the objects; "
                "none were given"
            )
        self.sim = sim or SimConfig()
        self.rule = rule
        self.platforms = {o.object_id: o for o in platforms}
        self.ik = HumanoidIK(self.sim)
        self.segments: list[ClimbSegment] = []
        self.skipped: list[dict[str, Any]] = []
        self.scales: dict[str, float] = {}
        for rec in load_climb_records(clips):
            if rec.joints is None or np.asarray(rec.joints).shape[1:] != (24, 3):
                raise ValueError(
                    f"climb clip {rec.name!r}: needs SMPL-24 joints (T, 24, 3), got "
                    f"{None if rec.joints is None else np.asarray(rec.joints).shape}"
                )
            if abs(rec.fps - FPS) > 1e-6:
                rec = rec.resample(FPS)
            joints = np.asarray(rec.joints, float)
            s = leg_scale(joints)
            self.scales[rec.name] = s
            joints = joints * s
            for k, ev in enumerate(find_climbs(joints, FPS, rule)):
                plat = choose_platform(platforms, ev.step_m)
                row = {
                    "source_clip": rec.name,
                    "name": f"{rec.name}#{k}",
                    "frames": [ev.start, ev.stop],
                    "step_height_m": ev.step_m,
                    "low_level_m": ev.low.level_m,
                    "high_level_m": ev.high.level_m,
                    "transition_s": ev.transition_s,
                }
                if ev.reason:
                    self.skipped.append({**row, "reason": ev.reason})
                    continue
                if abs(plat.top_height() - ev.step_m) > max_height_mismatch_m:
                    self.skipped.append(
                        {
                            **row,
                            "reason": f"no platform within {max_height_mismatch_m} m of the step "
                            f"(closest {plat.object_id} top {plat.top_height():.3f} m)",
                        }
                    )
                    continue
                seg = build_segment(joints, ev, plat, self.ik, f"{rec.name}#{k}", rec.name, rule, ik_iters)
                seg.meta["leg_scale"] = s
                self.segments.append(seg)
        if not self.segments:
            raise ValueError(f"climb reference: no climb-up segment kept (skipped: {self.skipped})")
        self.checks = [check_segment(c, self.platforms[c.object_id], self.sim) for c in self.segments]
        self.motion = ReferenceMotion.from_qpos([(c.name, c.qpos, c.fps) for c in self.segments], self.sim)
        self.tracking = [
            TrackingClip(
                pb.name,
                pb.qpos[:, 7:].copy(),
                pb.qvel[:, 6:].copy(),
                pb.body_pos,
                np.broadcast_to(c.obj_pos, (len(pb.qpos), 3)).copy(),
            )
            for c, pb in zip(self.segments, self.motion.clips, strict=False)
        ]

    def amp_transitions(self) -> np.ndarray:
        """(M, 2, amp_dim) consecutive AMP feature pairs of every segment."""
        return self.motion.amp_transitions()

    def sample_state(self, rng: np.random.Generator, **_: Any) -> InteractionState:
        """A random frame of a random segment: humanoid root xy moved to 0, the platform where the segment has it."""
        c = int(rng.integers(len(self.segments)))
        return self.state_at(c, int(rng.integers(len(self.motion.clips[c].qpos))))

    def rsi_clip_indices(self) -> list[int]:
        """Indices of the segments RSI starts come from (all of them)."""
        return list(range(len(self.segments)))

    def state_at(self, clip: int, frame: int) -> InteractionState:
        """Segment ``clip``'s frame ``frame`` as an RSI start: ``qpos``/``qvel`` with the root xy at 0, ``obj_pos`` the
        platform centre relative to it (m, clip frame), identity ``obj_quat`` (platform yaw = clip-frame yaw)."""
        seg = self.segments[clip]
        return object_clip_start(
            self.motion.clips[clip], frame, seg.object_id, seg.obj_pos, self.tracking[clip]
        )

    def manifest(self) -> dict[str, Any]:
        """Reference-set manifest: per segment its source clip, frames, step height, platform, IK error and playback
        check (``source: mocap_ik``), the worst figures, the skipped climbs and per source clip IK error."""
        rows = [
            {"clip": c.name, "object_id": c.object_id, "source": "mocap_ik", "fps": c.fps, **c.meta, **chk}
            for c, chk in zip(self.segments, self.checks, strict=False)
        ]
        keys = (
            "max_object_penetration_m",
            "max_floor_penetration_m",
            "max_joint_limit_excess_rad",
            "max_foot_skate_m",
            "ik_max_error_m",
            "ik_mean_error_m",
        )
        worst = {k: float(np.nanmax([r[k] for r in rows])) for k in keys}
        per_source: dict[str, dict[str, float]] = {}
        for c in self.segments:
            e = per_source.setdefault(
                c.source, {"segments": 0, "frames": 0, "_sum": 0.0, "ik_max_error_m": 0.0}
            )
            e["segments"] += 1
            e["frames"] += c.ik_error_m.shape[0]
            e["_sum"] += float(c.ik_error_m.sum())
            e["ik_max_error_m"] = max(e["ik_max_error_m"], float(c.ik_error_m.max()))
        for e in per_source.values():
            e["ik_mean_error_m"] = e.pop("_sum") / (e["frames"] * 15)
        return {
            "kind": "climb_mocap",
            "clips": rows,
            "worst": worst,
            "skipped": self.skipped,
            "per_source": per_source,
            "leg_scale": self.scales,
            "how": "padhoi.sim.climb_reference: joints-only climb mocap, scaled by leg length, segmented into "
            "climb-ups, placed on the closest-height platform, DLS position IK on the humanoid MJCF",
        }


__all__ = ["CLIMB_FAMILIES", "ClimbMocapReference", "load_climb_records"]
