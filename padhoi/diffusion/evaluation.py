"""Evaluation of a trained diffusion model on held-out windows: CHOIS metric table (paper layout).

One sample per test window (fixed seed), conditioned on the window's own CHOIS mask, scored against
the reference window with ``padhoi.metrics``. All metrics in the canonical frame of the window (a
rigid transform of the world, so every metric is unchanged).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from padhoi.dataset.features import OBJ_XY, features_to_sequence, project_to_rotation
from padhoi.diffusion.configuration_diffusion import GuidanceConfig
from padhoi.diffusion.guidance import Guidance, TorchSDF
from padhoi.diffusion.long_horizon import features_to_smpl_params
from padhoi.diffusion.train import TrainedDiffusion, collate_windows
from padhoi.metrics import (
    average_contact_scores,
    contact_scores,
    floor_penetration,
    foot_sliding,
    hand_contact,
    hand_jpe,
    hand_penetration,
    hand_signed_distance,
    mpjpe,
    object_orientation_error,
    object_translation_error,
    root_translation_error,
    start_end_object_error,
    waypoint_xy_error,
)
from padhoi.progress import progress_bar

ObjectSDF = Callable[[str, np.ndarray], np.ndarray]  # (object_id, object-frame points (..., 3)) -> (...)
HandVertices = Callable[[dict[str, np.ndarray]], np.ndarray]  # smpl params of one window -> (T, V, 3) world

# Paper (CHOIS) table layout: group -> [(column, key, format)]
TABLE_LAYOUT: list[tuple[str, list[tuple[str, str]]]] = [
    ("Condition matching", [("T_s↓", "T_s"), ("T_e↓", "T_e"), ("T_xy↓", "T_xy")]),
    (
        "Human motion",
        [
            ("Hand JPE↓", "hand_JPE"),
            ("MPJPE↓", "MPJPE"),
            ("T_root↓", "T_root"),
            ("FS↓", "FS"),
            ("Floor pen.↓", "floor_pen"),
        ],
    ),
    (
        "Interaction",
        [("C_prec↑", "C_prec"), ("C_rec↑", "C_rec"), ("F1↑", "C_F1"), ("C_%↑", "C_%"), ("P_hand↓", "P_hand")],
    ),
    ("GT difference", [("T_obj↓", "T_obj"), ("O_obj↓", "O_obj")]),
]


@dataclass
class WindowScores:
    object_id: str
    values: dict[str, float]
    contact: object  # ContactScores


def score_window(
    pred: np.ndarray,
    gt: np.ndarray,
    mask: np.ndarray,
    length: int,
    object_id: str,
    sdf: ObjectSDF,
    hand_vertices: HandVertices | None = None,
    contact_threshold: float = 0.05,
    zero_division: str = "zero",
) -> WindowScores:
    """All metrics of one window; ``pred``/``gt`` ``(W, D)`` raw features, ``mask (W, D)`` its conditions."""
    p = features_to_sequence(pred[:length].astype(np.float64))
    g = features_to_sequence(gt[:length].astype(np.float64))
    p_rot = project_to_rotation(p["obj_rot"])
    g_rot = project_to_rotation(g["obj_rot"])
    obj_sdf = lambda pts: sdf(object_id, pts)  # noqa: E731
    t_s, t_e = start_end_object_error(p["obj_trans"], g["obj_trans"][0], g["obj_trans"][-1])
    wp = [f for f in range(1, length - 1) if mask[f, OBJ_XY].all()]
    vals = {
        "T_s": t_s,
        "T_e": t_e,
        "T_xy": waypoint_xy_error(p["obj_trans"], wp, g["obj_trans"][wp, :2]) if wp else float("nan"),
        "hand_JPE": hand_jpe(p["joints"], g["joints"]),
        "MPJPE": mpjpe(p["joints"], g["joints"]),
        "T_root": root_translation_error(p["joints"], g["joints"]),
        "FS": foot_sliding(p["joints"]) if length >= 2 else float("nan"),
        "floor_pen": floor_penetration(p["joints"]),
        "T_obj": object_translation_error(p["obj_trans"], g["obj_trans"]),
        "O_obj": object_orientation_error(p_rot, g_rot),
    }
    pred_c = hand_contact(
        hand_signed_distance(p["joints"], p["obj_trans"], p_rot, obj_sdf), contact_threshold
    )
    gt_c = hand_contact(hand_signed_distance(g["joints"], g["obj_trans"], g_rot, obj_sdf), contact_threshold)
    cs = contact_scores(pred_c, gt_c, zero_division)  # type: ignore[arg-type]
    if hand_vertices is not None:
        verts = hand_vertices(features_to_smpl_params(pred[:length]))
        vals["P_hand"] = hand_penetration(verts, p["obj_trans"], p_rot, obj_sdf)
    else:  # hand joints only (documented fallback: a lower bound of the vertex-based value)
        vals["P_hand"] = hand_penetration(p["joints"][:, 22:24], p["obj_trans"], p_rot, obj_sdf)
    return WindowScores(object_id, vals, cs)


def aggregate(scores: Sequence[WindowScores]) -> dict[str, float]:
    """Mean over windows of every metric (NaN-aware) + contact averages + window count."""
    if not scores:
        return {"windows": 0}
    keys = scores[0].values.keys()
    out: dict[str, float] = {}
    for k in keys:
        arr = np.asarray([s.values[k] for s in scores], np.float64)
        out[k] = float(np.nanmean(arr)) if np.any(~np.isnan(arr)) else float("nan")
    out.update(average_contact_scores([s.contact for s in scores]))  # type: ignore[list-item]
    out["windows"] = len(scores)
    return out


def evaluate_dataset(
    trained: TrainedDiffusion,
    dataset,
    sdf: ObjectSDF,
    method: str = "ddim",
    steps: int = 50,
    seed: int = 0,
    batch_size: int = 32,
    max_windows: int | None = None,
    hand_vertices: HandVertices | None = None,
    contact_threshold: float = 0.05,
    zero_division: str = "zero",
    inpaint: bool = False,
    guidance: GuidanceConfig | None = None,
    torch_sdf: TorchSDF | None = None,
) -> list[WindowScores]:
    """Sample one window per dataset item (batched, seeded by ``seed`` + batch index) and score it; ``inpaint``
    as ``HOISampler.sample`` (False: the conditions are model inputs only); ``guidance`` guides the last steps
    (``padhoi.diffusion.guidance``) with the model's BPS basis and ``torch_sdf`` (contact and penetration terms)."""
    dim = trained.sampler.cfg.feature_dim
    n = len(dataset) if max_windows is None else min(len(dataset), max_windows)
    scores: list[WindowScores] = []
    for b0 in progress_bar(range(0, n, batch_size), desc="evaluate", leave=False):
        items = [dataset[i] for i in range(b0, min(n, b0 + batch_size))]
        batch = collate_windows(items)
        gt = batch["motion"].numpy()[..., :dim]
        mask = batch["cond_mask"].numpy()[..., :dim]
        emb = trained.text.encode(batch["text"])
        lengths = batch["length"].numpy()
        guide = (
            None
            if guidance is None
            else Guidance(guidance, trained.bps_basis, [str(i["object_id"]) for i in items], torch_sdf)
        )
        pred = trained.sampler.sample(
            gt,
            mask,
            batch["bps"].numpy(),
            emb,
            lengths,
            method=method,
            steps=steps,
            seed=seed + b0,
            inpaint=inpaint,
            guidance=guide,
        )
        for j, item in enumerate(items):
            scores.append(
                score_window(
                    pred[j],
                    gt[j],
                    mask[j],
                    int(lengths[j]),
                    str(item["object_id"]),
                    sdf,
                    hand_vertices,
                    contact_threshold,
                    zero_division,
                )
            )
    return scores


def _fmt(v: float | None) -> str:
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return "–"
    return f"{v:.2f}" if abs(v) >= 0.01 or v == 0 else f"{v:.3f}"


def results_markdown(results: dict[str, dict[str, float]]) -> str:
    """Markdown table in the paper's layout; ``results`` = {row name (e.g. 'seen'): aggregate dict}."""
    cols = [(g, c, k) for g, items in TABLE_LAYOUT for c, k in items]
    groups = " | ".join(f"{g} ({len(items)})" for g, items in TABLE_LAYOUT)
    lines = [
        f"Groups: {groups}. Distances in cm; C_* in [0, 1]; P_hand in cm; O_obj unitless.",
        "",
        "| Objects | windows | " + " | ".join(c for _, c, _ in cols) + " |",
        "|---|---:|" + "---:|" * len(cols),
    ]
    for name, agg in results.items():
        lines.append(
            f"| {name} | {int(agg.get('windows', 0))} | "
            + " | ".join(_fmt(agg.get(k)) for _, _, k in cols)
            + " |"
        )
    return "\n".join(lines) + "\n"
