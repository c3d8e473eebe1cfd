"""Retargeting quality table (the paper's Table 3): Mapping+IK vs Coarse vs Coarse+Refine.

Metrics (docs/paper.md#metrics, through ``padhoi.metrics``): C_prec, C_rec, C_F1, C_% (hand joint within
0.05 m of the surface; reference = simulator contact indicators for rollouts, or the same rule on
the ground-truth joints for held-out real motion), P_hand (cm, mean over hand vertices and frames
of max(−φ, 0)) and MPJPE (cm, root-relative, 24 joints) against paired ground truth when it exists.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from padhoi.metrics import average_contact_scores, hand_penetration, mpjpe, sequence_contact_scores
from padhoi.retarget.apply import coarse_retarget
from padhoi.retarget.body_utils import BodyModelLike, forward_at_pelvis, hand_vertex_ids
from padhoi.retarget.configuration_retarget import IKConfig, RefineConfig, RetargetEvalConfig
from padhoi.retarget.ik import PoseSolution, mapping_ik
from padhoi.retarget.modeling_retarget import CoarseRetargeter
from padhoi.retarget.refine import refine_motion

VARIANTS = ("Mapping+IK", "Coarse", "Coarse+Refine")


@dataclass
class EvalEpisode:
    """One evaluation episode: humanoid ``body_pos (T,15,3)``/``body_quat (T,15,4)``, object pose
    ``obj_trans (T,3)``/``obj_rot (T,3,3)`` with its object-frame ``sdf``, reference ``contacts (T,2)``
    (simulator) or ``gt_joints (T,24,3)`` (real playback; contacts then by the 0.05 m rule)."""

    name: str
    fps: float
    body_pos: np.ndarray
    body_quat: np.ndarray
    obj_trans: np.ndarray
    obj_rot: np.ndarray
    sdf: Callable[[Any], Any]
    contacts: np.ndarray | None = None
    gt_joints: np.ndarray | None = None
    object_id: str = ""


def _hand_vertices(body: BodyModelLike, pose: PoseSolution, betas: torch.Tensor) -> np.ndarray:
    ids = hand_vertex_ids(body)
    with torch.no_grad():
        _, _, verts = forward_at_pelvis(
            body, pose.pelvis, pose.root_rot, pose.local_rot, betas, vertices=True
        )
    return torch.cat([verts[:, ids["left_hand"]], verts[:, ids["right_hand"]]], 1).numpy()


def variant_metrics(
    body: BodyModelLike, pose: PoseSolution, betas: torch.Tensor, ep: EvalEpisode, threshold: float
):
    """Contact scores, P_hand (cm) and MPJPE (cm, None without ground truth) of one variant on one episode."""
    joints = pose.joints.numpy()
    reference_contacts = None if ep.contacts is None else np.asarray(ep.contacts, bool)
    scores = sequence_contact_scores(
        joints,
        ep.obj_trans,
        ep.obj_rot,
        ep.sdf,
        gt_contact=reference_contacts,
        gt_joints=None if reference_contacts is not None else ep.gt_joints,
        threshold=threshold,
    )
    p_hand = hand_penetration(_hand_vertices(body, pose, betas), ep.obj_trans, ep.obj_rot, ep.sdf)
    err = mpjpe(joints, ep.gt_joints) if ep.gt_joints is not None else None
    return scores, p_hand, err


def evaluate_variants(
    episodes: list[EvalEpisode],
    body: BodyModelLike,
    betas: np.ndarray,
    pelvis_offset: np.ndarray,
    model: CoarseRetargeter,
    ik_config: IKConfig,
    refine_config: RefineConfig,
    eval_config: RetargetEvalConfig,
    progress=None,
) -> tuple[dict[str, dict[str, float | None]], dict[str, list[PoseSolution]]]:
    """Run the three variants on every episode → (table ``{variant: {metric: value}}``, poses per variant)."""
    if not episodes:
        raise ValueError(
            "evaluate_variants needs at least one episode (no held-out clip with an object was found)"
        )
    b = torch.as_tensor(betas, dtype=torch.float32)
    per: dict[str, list] = {v: [] for v in VARIANTS}
    poses: dict[str, list[PoseSolution]] = {v: [] for v in VARIANTS}
    for i, ep in enumerate(episodes):
        if progress is not None:
            progress(i / len(episodes), f"evaluating {ep.name}")
        ik = mapping_ik(body, betas, pelvis_offset, ep.body_pos, ep.body_quat, ik_config)
        coarse = coarse_retarget(
            model,
            body,
            betas,
            pelvis_offset,
            ep.body_pos,
            ep.body_quat,
            ep.fps,
            decode_frames=eval_config.decode_frames,
        )
        sim_contacts = ep.contacts
        if sim_contacts is None:  # real playback: the reference contact labels play the simulator's role
            from padhoi.metrics import hand_contact, hand_signed_distance

            sim_contacts = hand_contact(
                hand_signed_distance(ep.gt_joints, ep.obj_trans, ep.obj_rot, ep.sdf),
                eval_config.contact_threshold,
            )
        rr = refine_motion(
            body,
            coarse.pelvis,
            coarse.root_rot,
            coarse.local_rot,
            b,
            torch.as_tensor(ep.obj_trans, dtype=torch.float32),
            torch.as_tensor(ep.obj_rot, dtype=torch.float32),
            _torch_sdf(ep.sdf),
            sim_contacts,
            refine_config,
        )
        refined = PoseSolution(coarse.pelvis, coarse.root_rot, rr.local_rot, rr.joints)
        for name, pose in zip(VARIANTS, (ik, coarse, refined), strict=False):
            per[name].append(variant_metrics(body, pose, b, ep, eval_config.contact_threshold))
            poses[name].append(pose)
    table: dict[str, dict[str, float | None]] = {}
    for name in VARIANTS:
        rows = per[name]
        c = average_contact_scores([r[0] for r in rows])
        errs = [r[2] for r in rows if r[2] is not None]
        table[name] = {
            **c,
            "P_hand": float(np.mean([r[1] for r in rows])),
            "MPJPE": float(np.mean(errs)) if errs else None,
            "episodes": len(rows),
        }
    return table, poses


def _torch_sdf(sdf: Callable[[Any], Any]) -> Callable[[torch.Tensor], torch.Tensor]:
    """Object SDFs of ``padhoi.objects`` accept torch tensors directly (differentiable); keep as is."""
    return sdf


def table_markdown(table: dict[str, dict[str, float | None]], title: str = "Retargeting quality") -> str:
    """Markdown table with columns C_prec, C_rec, C_F1, C_%, P_hand (cm), MPJPE (cm)."""
    cols = ("C_prec", "C_rec", "C_F1", "C_%", "P_hand", "MPJPE")
    lines = [
        f"### {title}",
        "",
        "| variant | " + " | ".join(c + (" (cm)" if c in ("P_hand", "MPJPE") else "") for c in cols) + " |",
        "|---|" + "---:|" * len(cols),
    ]
    for name, row in table.items():
        vals = [
            "–" if row.get(c) is None else f"{row[c]:.3f}" if c != "MPJPE" else f"{row[c]:.2f}" for c in cols
        ]
        lines.append(f"| {name} | " + " | ".join(vals) + " |")
    return "\n".join(lines) + "\n"


def write_table(
    table: dict[str, Any], out_dir: str | Path, meta: dict[str, Any] | None = None
) -> tuple[Path, Path]:
    """Write ``retarget_quality.md`` and ``retarget_quality.json`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md, js = out / "retarget_quality.md", out / "retarget_quality.json"
    md.write_text(table_markdown(table))
    js.write_text(json.dumps({"table": table, **(meta or {})}, indent=2))
    return md, js


def write_side_by_side_video(
    poses: dict[str, PoseSolution],
    episode: EvalEpisode,
    path: str | Path,
    frames: int,
    obj_half_extents: np.ndarray | None = None,
) -> Path:
    """Side-by-side stick-figure video (``padhoi.viz``) of the three variants, frames concatenated horizontally."""
    from padhoi.geometry.rotations import matrix_to_quat
    from padhoi.viz.skeleton import render_skeleton_frames
    from padhoi.viz.video import write_video_and_strip

    n = min(frames, episode.body_pos.shape[0])
    obj_q = matrix_to_quat(np.asarray(episode.obj_rot[:n], np.float64))
    panels = [
        render_skeleton_frames(
            poses[v].joints.numpy()[:n],
            "smpl22",
            obj_trans=episode.obj_trans[:n],
            obj_rot=obj_q,
            obj_half_extents=obj_half_extents,
            title=v,
            size_px=320,
        )
        for v in VARIANTS
    ]
    side_by_side = [np.concatenate(f, axis=1) for f in zip(*panels, strict=False)]
    return write_video_and_strip(side_by_side, path, fps=episode.fps)[0]  # + variants_strip.png beside it
