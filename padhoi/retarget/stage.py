"""Stages of the retargeting component (``StageSpec`` objects; the lead wires them in).

* ``body_shape``  (section ``body_shape``: BodyShapeConfig; shared ``body``): ``betas.npy (B,)``,
  ``pelvis_offset.npy (3,)``, ``shape_fit.json``.
* ``retargeter``  (``retargeter``: RetargeterTrainConfig; upstream motions, body_shape): ``model.pt``,
  ``loss_curve.json``, ``holdout.json``; checkpoints outside the artifact (resumable). With
  ``use_shipped`` the model in ``padhoi/assets/retargeter/`` is reused when its manifest's config hash and
  training-data fingerprint match (``padhoi.retarget.shipped``; its files join the key), else it trains.
* ``retarget``    (``retarget``: RetargetApplyConfig; upstream rollouts, retargeter, body_shape, objects):
  ``records/`` MotionRecords (smpl22, source "sim"), ``figures.json``.
* ``refine``      (``refine``: RefineConfig; upstream retarget, objects, rollouts): ``records/``, ``figures.json``.
* ``retarget_eval`` (``retarget_eval``: RetargetEvalConfig; shared body, refine; upstream motions,
  retargeter, body_shape, objects): ``retarget_quality.md``/``.json`` on held-out real motion.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import torch

from padhoi.stage import StageContext, StageSpec

T = TypeVar("T")


def _body(ctx: StageContext):
    from padhoi.body.configuration_body import BodyConfig
    from padhoi.body.kinematic import load_body_model

    cfg = ctx.shared.get("body") or BodyConfig()
    return load_body_model(cfg), cfg


def _records_dir(folder: Path) -> Path:
    return folder / "records" if (folder / "records").is_dir() else folder


def _episodes_dir(folder: Path) -> Path:
    return folder / "episodes" if (folder / "episodes").is_dir() else folder


def balanced_cap(
    items: list[T],
    task_of: Callable[[T], str],
    cap: int | None,
    group_of: Callable[[T], str] | None = None,
) -> list[T]:
    """At most ``cap`` of ``items`` (all if None), taken round-robin over their tasks in order of first appearance,
    each task's items in their order: a cap thins every task, never silently drops one. ``group_of`` (e.g. the
    object's library split): within a task the items alternate over its groups (in order of first appearance), so
    a cap keeps a task's unseen-object episodes too."""
    if cap is None or cap >= len(items):
        return list(items)
    queues: dict[str, list[T]] = {}
    for item in items:
        queues.setdefault(task_of(item), []).append(item)
    if group_of is not None:
        for task, queue in queues.items():
            groups: dict[str, list[T]] = {}
            for item in queue:
                groups.setdefault(group_of(item), []).append(item)
            mixed: list[T] = []
            while any(groups.values()):
                mixed += [g.pop(0) for g in groups.values() if g]
            queues[task] = mixed
    chosen: list[T] = []
    while len(chosen) < cap:
        for queue in queues.values():
            if queue and len(chosen) < cap:
                chosen.append(queue.pop(0))
    order = {id(x): i for i, x in enumerate(items)}
    return sorted(chosen, key=lambda x: order[id(x)])


def kept_episodes(rollouts: Path, cap: int | None) -> tuple[list[tuple[int, Any]], dict[str, Any]]:
    """D_sim: the rollouts' kept episodes as ``(index in the rollouts, EpisodeRecord)``, capped with
    ``balanced_cap``; and figures saying what was dropped and why (``episodes.json`` reasons)."""
    from padhoi.sim.episode import read_episodes

    episodes = read_episodes(_episodes_dir(rollouts))
    rows_file = rollouts / "episodes.json"
    rows = json.loads(rows_file.read_text()) if rows_file.is_file() else []
    kept = [(i, ep) for i, ep in enumerate(episodes) if ep.figures.get("kept", 1.0) >= 0.5]
    chosen = balanced_cap(kept, lambda pair: pair[1].task, cap)
    tasks = sorted({ep.task for ep in episodes})
    figures = {
        "rollout_episodes": len(episodes),
        "dropped_by_filter": len(episodes) - len(kept),
        "dropped_reasons": {
            why: sum(why in row.get("reasons", []) for row in rows) for why in ("fell", "failed", "short")
        },
        "left_out_by_cap": len(kept) - len(chosen),
        "episodes_per_task": {t: sum(ep.task == t for _, ep in chosen) for t in tasks},
    }
    return chosen, figures


def _library(folder: Path):
    from padhoi.objects import load_library

    return load_library(folder)


def _obj_pose(quat: np.ndarray) -> np.ndarray:
    from padhoi.geometry.rotations import quat_to_matrix

    return quat_to_matrix(np.asarray(quat, np.float64))


# --------------------------------------------------------------------------- body_shape
def run_body_shape(ctx: StageContext) -> dict[str, Any]:
    from padhoi.retarget.shape import fit_body_shape, save_shape

    torch.set_num_threads(1)
    body, bcfg = _body(ctx)
    bound = ctx.config.beta_bound or (0.5 if bcfg.backend == "anny" else 3.0)
    fit = fit_body_shape(body, ctx.config, beta_bound=bound, progress=ctx.progress)
    save_shape(fit, ctx.out_dir)
    return fit.figures()


# --------------------------------------------------------------------------- retargeter (train)
def holdout_split(records: list[Any], holdout: tuple[str, ...]) -> tuple[list[Any], list[Any]]:
    """Split rotation-carrying smpl22 records into (train, held out). Empty ``holdout`` = the last one
    (only when at least two exist, so training never starves)."""
    usable = [r for r in records if r.skeleton == "smpl22" and r.has_rotations]
    if not usable:
        raise ValueError(
            "motions artifact holds no smpl22 record with rotations; the retargeter has nothing to train on"
        )
    if holdout:
        held = [r for r in usable if any(r.name == h or r.name.startswith(h) for h in holdout)]
    else:
        held = usable[-1:] if len(usable) >= 2 else []
    names = {r.name for r in held}
    return [r for r in usable if r.name not in names], held


def run_retargeter(ctx: StageContext) -> dict[str, Any]:
    from padhoi.motion.record import read_records
    from padhoi.retarget.apply import coarse_retarget
    from padhoi.retarget.modeling_retarget import (
        default_checkpoint_root,
        load_model,
        save_model,
        train_retargeter,
    )
    from padhoi.retarget.paired import augment, build_pairs, clip_from_record, humanoid_playback
    from padhoi.retarget.shape import load_shape
    from padhoi.retarget.shipped import config_hash, data_fingerprint, match_shipped

    cfg = ctx.config
    torch.set_num_threads(cfg.num_threads)
    body, bcfg = _body(ctx)
    betas, offset = load_shape(ctx.inputs["body_shape"])
    records = read_records(_records_dir(ctx.inputs["motions"]))
    train, held = holdout_split(records, cfg.holdout_clips)
    clips = augment(train, cfg.augmentation)
    pairs = build_pairs(clips, body, betas)
    fingerprint = data_fingerprint(train, bcfg)
    shipped, why = match_shipped(cfg, fingerprint, betas)
    if shipped is not None:  # the same recipe on the same data was trained longer offline: reuse it
        model, _, _ = load_model(shipped)
        curve = json.loads((shipped / "loss_curve.json").read_text())
        manifest = json.loads((shipped / "manifest.json").read_text())
        steps, resumed, seconds = int(manifest["steps"]), int(manifest["steps"]), 0.0
    else:
        ck_root = Path(cfg.checkpoint_dir) if cfg.checkpoint_dir else default_checkpoint_root()
        result = train_retargeter(
            pairs,
            body,
            betas,
            cfg,
            ck_root,
            resume_extra=dict(sorted(ctx.upstream_keys.items())),
            progress=ctx.progress,
        )
        model, curve, steps, resumed, seconds = (
            result.model,
            result.loss_curve,
            result.steps_done,
            result.resumed_from,
            result.seconds,
        )
    save_model(model, ctx.out_dir / "model.pt", betas, offset)
    (ctx.out_dir / "loss_curve.json").write_text(json.dumps(curve))
    held_err = []
    for r in held:
        clip = clip_from_record(r)
        joints, _, pos, quat = humanoid_playback(clip, body, betas)
        pose = coarse_retarget(model, body, betas, offset, pos, quat, clip.fps)
        held_err.append(
            float(
                np.linalg.norm(
                    (pose.joints.numpy() - pose.joints.numpy()[:, :1]) - (joints - joints[:, :1]), axis=-1
                ).mean()
                * 100
            )
        )
    (ctx.out_dir / "holdout.json").write_text(
        json.dumps({"train": [r.name for r in train], "held_out": [r.name for r in held]})
    )
    return {
        "train_clips": len(train),
        "augmented_clips": len(pairs),
        "train_frames": pairs.frames,
        "steps": steps,
        "resumed_from_step": resumed,
        "train_seconds": seconds,
        "final_loss": curve[-1]["loss"] if curve else None,
        "source": "shipped" if shipped is not None else "train",
        "shipped_reason": why,
        "config_hash": config_hash(cfg),
        "data_fingerprint": fingerprint,
        "heldout_mpjpe_cm": float(np.mean(held_err)) if held_err else None,
    }


# --------------------------------------------------------------------------- retarget (apply)
def _contact_figures(body, records, episodes, library, poses_key: str = "") -> dict[str, float]:
    from padhoi.metrics import average_contact_scores, hand_penetration, sequence_contact_scores
    from padhoi.retarget.apply import record_pose
    from padhoi.retarget.evaluate import _hand_vertices
    from padhoi.retarget.ik import PoseSolution

    scores, pens = [], []
    for rec, ep in zip(records, episodes, strict=False):
        if rec.obj_id is None or rec.obj_trans is None:
            continue
        sdf = library[rec.obj_id].sdf
        rot = _obj_pose(rec.obj_rot)
        scores.append(sequence_contact_scores(rec.joints, rec.obj_trans, rot, sdf, gt_contact=ep.contacts))
        pelvis, root, local = record_pose(rec)
        pose = PoseSolution(pelvis, root, local, torch.as_tensor(rec.joints))
        pens.append(
            hand_penetration(_hand_vertices(body, pose, torch.as_tensor(rec.betas)), rec.obj_trans, rot, sdf)
        )
    if not scores:
        return {}
    return {**average_contact_scores(scores), "P_hand_cm": float(np.mean(pens))}


def run_retarget(ctx: StageContext) -> dict[str, Any]:
    import time

    from padhoi.motion.record import write_records
    from padhoi.retarget.apply import coarse_retarget_many, pose_to_record
    from padhoi.retarget.modeling_retarget import load_model

    cfg = ctx.config
    torch.set_num_threads(cfg.num_threads)
    body, _ = _body(ctx)
    model, betas, offset = load_model(ctx.inputs["retargeter"])
    chosen, selection = kept_episodes(Path(ctx.inputs["rollouts"]), cfg.max_episodes)
    episodes = [ep for _, ep in chosen]
    library = _library(ctx.inputs["objects"])
    records, t0, frames = [], time.perf_counter(), 0
    chunk = 16  # episodes per coarse_retarget_many call: their windows share the network's batches
    for n, (i, ep) in enumerate(chosen):
        if n % chunk == 0:
            poses = coarse_retarget_many(
                model,
                body,
                betas,
                offset,
                [(e.body_pos, e.body_quat, e.fps) for _, e in chosen[n : n + chunk]],
                cfg.batch_size,
                cfg.decode_frames,
            )
        pose = poses[n % chunk]
        records.append(
            pose_to_record(
                pose,
                f"{i:05d}_{ep.task}_{ep.object_id}",
                ep.fps,
                betas,
                ep.object_id,
                ep.obj_pos,
                ep.obj_quat,
                ep.contacts,
                text=ep.text,
                task=ep.task,
                source="sim",
                meta={"episode_index": i, "seed": ep.seed, "success": ep.success},
            )
        )
        frames += ep.num_frames
        ctx.progress((n + 1) / max(len(chosen), 1), f"retargeted {n + 1}/{len(chosen)}")
    seconds = time.perf_counter() - t0
    write_records(ctx.out_dir / "records", records)
    figures = {
        "episodes": len(records),
        **selection,
        "frames": frames,
        "frames_per_second": frames / max(seconds, 1e-9),
        **_contact_figures(body, records, episodes, library),
    }
    (ctx.out_dir / "figures.json").write_text(json.dumps(figures, indent=2))
    return figures


# --------------------------------------------------------------------------- refine
def run_refine(ctx: StageContext) -> dict[str, Any]:
    from padhoi.geometry.rotations import matrix_to_quat
    from padhoi.motion.record import read_records, write_records
    from padhoi.retarget.apply import record_pose
    from padhoi.retarget.refine import refine_motion
    from padhoi.sim.episode import read_episodes

    cfg = ctx.config
    torch.set_num_threads(cfg.num_threads)
    body, _ = _body(ctx)
    library = _library(ctx.inputs["objects"])
    # a cap thins every task and keeps its unseen-object episodes (the evaluation's unseen_sim row)
    records = balanced_cap(
        read_records(_records_dir(ctx.inputs["retarget"])),
        lambda r: r.task,
        cfg.max_episodes,
        lambda r: library[r.obj_id].split if r.obj_id in library else "seen",
    )
    episodes = read_episodes(_episodes_dir(ctx.inputs["rollouts"]))
    out, per_episode = [], []
    for i, rec in enumerate(records):
        ep = episodes[int(rec.meta.get("episode_index", i))]
        if rec.obj_id is None or rec.obj_trans is None:
            out.append(rec)
            continue
        pelvis, root, local = record_pose(rec)
        rr = refine_motion(
            body,
            pelvis,
            root,
            local,
            torch.as_tensor(rec.betas),
            torch.as_tensor(rec.obj_trans),
            torch.as_tensor(_obj_pose(rec.obj_rot), dtype=torch.float32),
            library[rec.obj_id].sdf,
            ep.contacts,
            cfg,
        )
        per_episode.append(rr.figures)
        out.append(
            rec.replace(
                local_rot=matrix_to_quat(rr.local_rot.numpy().astype(np.float64)).astype(np.float32),
                joints=rr.joints.numpy().astype(np.float32),
                meta={**rec.meta, "refine": rr.figures},
            )
        )
        ctx.progress((i + 1) / max(len(records), 1), f"refined {i + 1}/{len(records)}")
    write_records(ctx.out_dir / "records", out)
    figures = {
        "episodes": len(out),
        "episodes_per_task": {t: sum(r.task == t for r in out) for t in sorted({r.task for r in out})},
        **_contact_figures(
            body, out, [episodes[int(r.meta.get("episode_index", i))] for i, r in enumerate(out)], library
        ),
    }
    if per_episode:
        figures["seconds_per_episode"] = float(np.mean([f["seconds"] for f in per_episode]))
        figures["hand_pen_depth_mean_m_before"] = float(
            np.mean([f["hand_pen_depth_mean_m_before"] for f in per_episode])
        )
        figures["hand_pen_depth_mean_m_after"] = float(
            np.mean([f["hand_pen_depth_mean_m_after"] for f in per_episode])
        )
    (ctx.out_dir / "figures.json").write_text(
        json.dumps({"summary": figures, "episodes": per_episode}, indent=2)
    )
    return figures


# --------------------------------------------------------------------------- quality table on held-out real motion
def heldout_eval_episodes(records: list[Any], body, betas: np.ndarray, library) -> list[Any]:
    """Held-out real clips with an object, played back through the humanoid features (EvalEpisode list)."""
    from padhoi.retarget.evaluate import EvalEpisode
    from padhoi.retarget.paired import clip_from_record, humanoid_playback

    out = []
    for r in records:
        if r.obj_id is None or r.obj_trans is None or r.obj_id not in set(library.ids):
            continue
        clip = clip_from_record(r)
        joints, _, pos, quat = humanoid_playback(clip, body, betas)
        out.append(
            EvalEpisode(
                r.name,
                clip.fps,
                pos,
                quat,
                r.obj_trans.astype(np.float64),
                _obj_pose(r.obj_rot),
                library[r.obj_id].sdf,
                contacts=None,
                gt_joints=joints,
                object_id=r.obj_id,
            )
        )
    return out


def heldout_sim_episodes(rollouts: Path, library, cap: int | None) -> list[Any]:
    """Kept simulator rollouts whose hands touch the object (none touch: every kept one), capped round-robin over
    tasks; the simulator's hand-object contacts are the ground truth (EvalEpisode list). The coarse retargeter never
    trains on simulator data, so every rollout is held out from it."""
    from padhoi.retarget.evaluate import EvalEpisode

    kept, _ = kept_episodes(rollouts, None)
    usable = [(i, ep) for i, ep in kept if ep.object_id in set(library.ids)]
    touching = [(i, ep) for i, ep in usable if ep.contacts.any()] or usable
    return [
        EvalEpisode(
            f"{i:05d}_{ep.task}_{ep.object_id}",
            ep.fps,
            ep.body_pos.astype(np.float64),
            ep.body_quat.astype(np.float64),
            ep.obj_pos.astype(np.float64),
            _obj_pose(ep.obj_quat),
            library[ep.object_id].sdf,
            contacts=ep.contacts,
            object_id=ep.object_id,
        )
        for i, ep in balanced_cap(touching, lambda pair: pair[1].task, cap)
    ]


def run_retarget_eval(ctx: StageContext) -> dict[str, Any]:
    from padhoi.motion.record import read_records
    from padhoi.retarget.configuration_retarget import RefineConfig
    from padhoi.retarget.evaluate import evaluate_variants, write_side_by_side_video, write_table
    from padhoi.retarget.modeling_retarget import load_model

    cfg = ctx.config
    torch.set_num_threads(cfg.num_threads)
    body, _ = _body(ctx)
    model, betas, offset = load_model(ctx.inputs["retargeter"])
    library = _library(ctx.inputs["objects"])
    if cfg.reference == "sim":
        episodes = heldout_sim_episodes(Path(ctx.inputs["rollouts"]), library, cfg.max_episodes)
        reference = "held-out simulator rollouts (the simulator's hand-object contacts as ground truth)"
    else:
        held_names = json.loads((ctx.inputs["retargeter"] / "holdout.json").read_text())["held_out"]
        records = read_records(_records_dir(ctx.inputs["motions"]), names=held_names)
        episodes = heldout_eval_episodes(records, body, betas, library)[: cfg.max_episodes]
        reference = "held-out real motion (contacts by the 0.05 m rule on ground truth)"
    if not episodes:
        raise ValueError(
            f"retarget_eval: no episodes to evaluate with reference={cfg.reference!r} (no kept rollout with an object "
            "of the library, or no held-out real clip); set retarget_eval.reference to the other one"
        )
    refine_cfg = ctx.shared.get("refine") or RefineConfig()
    table, poses = evaluate_variants(
        episodes, body, betas, offset, model, cfg.ik, refine_cfg, cfg, ctx.progress
    )
    write_table(
        table,
        ctx.out_dir,
        {"episodes": [e.name for e in episodes], "reference": reference},
    )
    if cfg.video:
        obj = library[episodes[0].object_id]
        half = np.asarray(obj.extents, np.float64) / 2 if hasattr(obj, "extents") else None
        write_side_by_side_video(
            {k: v[0] for k, v in poses.items()},
            episodes[0],
            ctx.out_dir / "variants.mp4",
            cfg.video_frames,
            half,
        )
    return {f"{v}/{k}": val for v, row in table.items() for k, val in row.items() if val is not None}


def _spec(name, section, upstream, run, shared, description) -> StageSpec:
    return StageSpec(
        name=name,
        schema_version=1,
        config_section=section,
        upstream=upstream,
        run=run,
        description=description,
        shared_sections=shared,
    )


BODY_SHAPE_STAGE = _spec(
    "body_shape",
    "body_shape",
    (),
    run_body_shape,
    ("body",),
    "fit β to the physics humanoid's bones and pelvis height",
)


def _shipped_retargeter_files(cfg):
    from padhoi.retarget.shipped import shipped_files

    return shipped_files(cfg)


RETARGETER_STAGE = dataclasses.replace(
    _spec(
        "retargeter",
        "retargeter",
        ("motions", "body_shape"),
        run_retargeter,
        ("body",),
        "train the coarse retargeter on paired real motion (or reuse the shipped model when recipe and data match)",
    ),
    external_inputs=_shipped_retargeter_files,
)
RETARGET_STAGE = _spec(
    "retarget",
    "retarget",
    ("rollouts", "retargeter", "body_shape", "objects"),
    run_retarget,
    ("body",),
    "coarse-retarget rollouts to SMPL-22",
)
REFINE_STAGE = _spec(
    "refine",
    "refine",
    ("retarget", "objects", "rollouts"),
    run_refine,
    ("body",),
    "contact-aware arm refinement",
)
RETARGET_EVAL_STAGE = _spec(
    "retarget_eval",
    "retarget_eval",
    ("motions", "rollouts", "retargeter", "body_shape", "objects"),
    run_retarget_eval,
    ("body", "refine"),
    "retargeting quality table (Table 4) on held-out simulator rollouts (or real motion)",
)
STAGES = (BODY_SHAPE_STAGE, RETARGETER_STAGE, RETARGET_STAGE, REFINE_STAGE, RETARGET_EVAL_STAGE)
