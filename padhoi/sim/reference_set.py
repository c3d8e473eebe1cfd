"""A task's motion reference set (the AMP reference clips and the RSI clips of one expert) with its playback checks.

``reference_set_manifest(reference_clips, rsi_clips, objects, task)`` plays every clip back in the simulator's joint
space and writes one row per clip: where it comes from (``deepmimic`` mocap, ``omomo_demo`` human–object mocap,
``authored`` from an object's geometry), frames, and the playback check:

* ``max_floor_penetration_m``: deepest humanoid geom below the floor (kinematic playback);
* ``max_joint_limit_excess_rad``: how far the clip's joint angles leave the humanoid's ranges (before clipping);
* ``foot_skate_m_s``: mean horizontal speed of a foot on the floor (``padhoi.metrics.posture.foot_skate``);
* human–object clips: ``valid_frac`` (frames that passed ``InteractionReference``'s physics check) and
  ``max_object_penetration_m``; authored clips: ``padhoi.sim.authored.check_clip`` figures;
* ``passed`` / ``failed``: every figure the row has is within ``PLAYBACK_LIMITS`` (the names of those that are not);
* ``posture``: mean hip / knee angles and torso tilt (``padhoi.metrics.posture``); for authored sit clips over the
  seated hold, with the pelvis height above the seat — the reference an expert's seated posture is compared with.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from padhoi.metrics.posture import foot_skate, posture_summary
from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.mjcf import humanoid_spec
from padhoi.sim.reference import PlaybackFrames

PLAYBACK_LIMITS: dict[str, float] = {
    "max_floor_penetration_m": 0.03,
    "max_object_penetration_m": 0.02,
    "max_joint_limit_excess_rad": 0.1,
    "foot_skate_m_s": 0.5,
    "max_foot_skate_m": 0.02,
}
"""A clip passes its playback check when every figure it has is at most these."""


def _floor_penetration(pb: PlaybackFrames, sim: SimConfig) -> float:
    """Deepest humanoid geom below the floor over the clip, m (kinematic playback in a humanoid-only scene)."""
    import mujoco

    from padhoi.sim.scene import Scene

    scene = Scene(sim, None, fixed=False, sensors=False)
    m, d = scene.model, scene.data
    low = np.inf
    for q in pb.qpos:
        d.qpos[:7] = q[:7]
        d.qpos[scene.joint_qpos_adr] = q[7:]
        mujoco.mj_kinematics(m, d)
        low = min(low, scene.min_humanoid_height())
    return float(max(0.0, -low))


def _row(name: str, source: str, pb: PlaybackFrames, sim: SimConfig, **extra: Any) -> dict[str, Any]:
    row = {
        "clip": name,
        "source": source,
        "fps": pb.fps,
        "max_floor_penetration_m": _floor_penetration(pb, sim),
        "max_joint_limit_excess_rad": float(humanoid_spec(sim).limit_excess(pb.qpos[:, 7:]).max()),
        "foot_skate_m_s": foot_skate(pb.body_pos, pb.fps),
        "posture": posture_summary(pb.body_pos, pb.body_quat, pb.fps),
        **extra,
        "frames": int(len(pb.qpos)),
    }
    failed = [k for k, lim in PLAYBACK_LIMITS.items() if k in row and row[k] > lim]
    return {**row, "passed": not failed, "failed": failed}


def reference_set_manifest(
    reference_clips: Sequence[str] | None,
    rsi_clips: Sequence[str] = (),
    objects: Any = None,
    task: str = "sit",
    sim: SimConfig | None = None,
) -> dict[str, Any]:
    """Rows of every clip of a ``TaskTrainConfig``'s ``reference_clips`` (None = all DeepMimic clips) and ``rsi_clips``
    (module docstring), ``objects`` as for ``make_vec_env``; plus ``seated_reference`` (sit: the authored clips'
    seated-hold posture, averaged) when authored sit clips are in the set."""
    from padhoi.motion.clip_ref import AUTHORED, CLIMB_DEMO, DEEPMIMIC, OMOMO_DEMO, ClipRef
    from padhoi.sim.authored import AuthoredReference
    from padhoi.sim.interaction_reference import InteractionReference
    from padhoi.sim.reference import ReferenceMotion, load_interaction_records
    from padhoi.sim.tasks import get_task
    from padhoi.sim.vec_env import _as_scene_objects

    sim = sim or SimConfig()
    names = list(reference_clips) if reference_clips is not None else []
    amp, rsi = {ClipRef.parse(c) for c in names}, {ClipRef.parse(c) for c in rsi_clips}
    every = list(dict.fromkeys(ClipRef.parse(c) for c in [*names, *rsi_clips]))
    deepmimic = [r.clip for r in map(ClipRef.parse, names) if r.kind == DEEPMIMIC]
    authored = [r.clip for r in every if r.kind == AUTHORED]
    climb = [r for r in every if r.kind == CLIMB_DEMO]
    mocap = [str(r) for r in every if r.kind == OMOMO_DEMO]
    rows: list[dict[str, Any]] = []
    if deepmimic or reference_clips is None:
        ref = ReferenceMotion.from_deepmimic(tuple(deepmimic) or None, sim=sim)
        rows += [_row(pb.name, "deepmimic", pb, sim, use="amp+rsi") for pb in ref.clips]
    objs = _as_scene_objects(objects, get_task(task)) if (mocap or authored or climb) else None
    if mocap:
        inter = InteractionReference(load_interaction_records(mocap), objs, sim)
        for c, pb in zip(inter.clips, inter.motion.clips, strict=False):
            rows.append(
                _row(
                    pb.name,
                    "omomo_demo",
                    pb,
                    sim,
                    object_id=c.object_id,
                    valid_frac=float(c.valid.mean()),
                    max_object_penetration_m=float(np.max(c.check["penetration_m"])),
                    use=("amp " if ClipRef.from_record(c.name) in amp else "")
                    + ("rsi" if ClipRef.from_record(c.name) in rsi else ""),
                )
            )
    if climb:
        from padhoi.sim.climb_reference import ClimbMocapReference

        climbs = ClimbMocapReference(
            objs, sim, clips=None if any(r.is_all for r in climb) else [r.clip for r in climb]
        )
        for seg, chk, pb in zip(climbs.segments, climbs.checks, climbs.motion.clips, strict=False):
            src = ClipRef.from_record(seg.source)
            use = " ".join(
                u for u, refs in (("amp", amp), ("rsi", rsi)) if src in refs or any(r.is_all for r in refs)
            )
            rows.append(
                _row(
                    pb.name,
                    "mocap_ik",
                    pb,
                    sim,
                    object_id=seg.object_id,
                    use=use,
                    **{k: v for k, v in chk.items() if k != "max_joint_limit_excess_rad"},
                    ik_mean_error_m=float(seg.ik_error_m.mean()),
                    ik_max_error_m=float(seg.ik_error_m.max()),
                    step_height_m=float(seg.meta.get("step_height_m", np.nan)),
                )
            )
    seated = None
    if authored:
        made = AuthoredReference(objs, tuple(authored), sim)
        seat_rows = []
        for c, chk, pb in zip(made.authored, made.checks, made.motion.clips, strict=False):
            use = " ".join(u for u, refs in (("amp", amp), ("rsi", rsi)) if ClipRef(AUTHORED, c.name) in refs)
            row = _row(pb.name, "authored", pb, sim, object_id=c.object_id, use=use, **chk)
            if c.seated_from >= 0:
                row["seated_posture"] = posture_summary(
                    pb.body_pos,
                    pb.body_quat,
                    pb.fps,
                    np.arange(c.seated_from, len(pb.qpos)),
                    c.meta["seat_top_m"],
                )
                seat_rows.append(row["seated_posture"])
            rows.append(row)
        if seat_rows:
            seated = {k: float(np.mean([r[k] for r in seat_rows])) for k in seat_rows[0] if k != "frames"}
    worst = {
        k: float(np.nanmax([r[k] for r in rows if k in r]))
        for k in (
            "max_floor_penetration_m",
            "max_joint_limit_excess_rad",
            "foot_skate_m_s",
            "max_object_penetration_m",
            "max_foot_skate_m",
        )
        if any(k in r for r in rows)
    }
    return {
        "task": task,
        "clips": rows,
        "worst": worst,
        "seated_reference": seated,
        "limits": PLAYBACK_LIMITS,
        "passed": int(sum(r["passed"] for r in rows)),
        "failed_clips": [r["clip"] for r in rows if not r["passed"]],
        "sources": sorted({r["source"] for r in rows}),
        "authored_note": "authored clips are made from the object's geometry (padhoi.sim.authored), not mocap"
        if authored
        else None,
    }


__all__ = ["PLAYBACK_LIMITS", "reference_set_manifest"]
