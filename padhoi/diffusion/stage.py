"""Stages ``diffusion`` (train on the shards artifact) and ``evaluate`` (CHOIS table on held-out windows).

``diffusion`` artifact: ``model.pt`` (EMA weights), ``config.json`` (DiffusionConfig), ``normalizer.npz``,
``losses.json`` + ``loss_curve.png``, ``text_cache.npz`` (per-prompt embeddings), ``start_template.npz``.
``evaluate`` artifact: ``results.json`` ({"seen": {...}, "unseen": {...}, "unseen_sim": {...}, "guidance": {...},
"_setup": {...}}: seen = the seen split's windows; unseen = unseen *real* objects' windows, as the paper; unseen_sim =
held-out procedural objects' simulated windows), ``results.md`` (paper layout), ``per_window.json``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from padhoi.diffusion.configuration_diffusion import DiffusionConfig, EvaluateConfig
from padhoi.paths import cache_root
from padhoi.stage import StageContext, StageSpec


def run_diffusion(ctx: StageContext) -> dict[str, Any]:
    from padhoi.dataset.loader import HOIWindowDataset
    from padhoi.diffusion.train import checkpoint_tag, train_diffusion
    from padhoi.text import CachedTextEncoder

    cfg: DiffusionConfig = ctx.config  # type: ignore[assignment]
    data = HOIWindowDataset(
        ctx.inputs["shards"],
        cfg.train_split,
        window=cfg.model.window,
        stride=cfg.train.window_stride,
        with_contacts=cfg.model.use_contacts,
        normalize=False,
    )
    if len(data) == 0:
        raise ValueError(
            f"diffusion: the shards artifact has no windows in split {cfg.train_split!r}; "
            "check shards.split or diffusion.train_split"
        )
    data.key = ctx.upstream_keys.get("shards", "")
    text = CachedTextEncoder(cfg.text, cache_root() / "text" / f"{cfg.text.kind}.npz")
    ckpt = (
        Path(cfg.train.checkpoint_dir)
        if cfg.train.checkpoint_dir
        else (cache_root() / "diffusion_checkpoints" / checkpoint_tag(cfg, data.key))
    )
    result = train_diffusion(cfg, data, ctx.out_dir, text, checkpoint_dir=ckpt, progress=ctx.progress)
    text.save()  # warm the shared cache too
    return {
        "train_windows": len(data),
        "steps": result.steps,
        "resumed_from": result.resumed_from,
        "final_loss": result.final_loss,
        "steps_per_second": result.steps_per_second,
        "parameters": result.parameters,
        "precision": result.precision,
        "device": result.device,
        "prompts_cached": len(text.cache),
    }


def object_sdf_from_artifact(objects_dir: Path):
    """``(object_id, object-frame points (..., 3)) -> φ (...)`` [m] of the objects library (``padhoi.objects``)."""
    from padhoi.dataset.episodes import library_sdf

    sdf = library_sdf(objects_dir)
    if sdf is None:
        raise RuntimeError(
            "evaluate: padhoi.objects is not importable; the object SDF comes from the objects library"
        )
    return sdf


def _guided_rows(ctx, cfg: EvaluateConfig, evaluate, data, unguided: dict, trained) -> dict[str, dict]:
    """The seen windows sampled again with guidance (same seeds): all terms, and with ``per_term`` each term that
    can act on this model alone (``available_terms``). ``evaluate(data, guidance, torch_sdf)`` scores the windows
    (``run_evaluate``'s one evaluation call)."""
    from padhoi.diffusion.evaluation import aggregate
    from padhoi.diffusion.guidance import TERMS, available_terms
    from padhoi.objects import load_library

    lib = load_library(Path(ctx.inputs["objects"]))

    def torch_sdf(object_id, points):
        return lib[object_id].sdf(points)

    variants = {"guided (all terms)": cfg.guidance}
    if cfg.guidance_rows == "per_term":
        zero = {f"w_{t}": 0.0 for t in TERMS}
        usable = available_terms(trained.config.model.use_contacts, True, trained.bps_basis is not None)
        for t in usable:
            w = getattr(cfg.guidance, f"w_{t}")
            if w > 0:
                variants[f"only {t}"] = cfg.guidance.model_copy(update={**zero, f"w_{t}": w})
    rows = {"unguided": unguided}
    for name, gcfg in variants.items():
        rows[name] = aggregate(evaluate(data, gcfg, torch_sdf))
    return rows


def _hand_vertex_fn(body_cfg):
    import torch

    from padhoi.body.kinematic import load_body_model
    from padhoi.geometry.rotations import quat_to_matrix

    body = load_body_model(body_cfg)
    ids = torch.cat([body.vertex_ids("left_hand"), body.vertex_ids("right_hand")])

    def fn(params: dict[str, np.ndarray]) -> np.ndarray:
        with torch.no_grad():
            verts = body.skin(
                torch.as_tensor(params["root_trans"]),
                quat_to_matrix(torch.as_tensor(params["root_rot"])),
                quat_to_matrix(torch.as_tensor(params["local_rot"])),
            )
        return verts[:, ids].double().numpy()

    return fn


def run_evaluate(ctx: StageContext) -> dict[str, Any]:
    from padhoi.dataset.loader import HOIWindowDataset
    from padhoi.diffusion.evaluation import aggregate, evaluate_dataset, results_markdown
    from padhoi.diffusion.train import load_trained

    cfg: EvaluateConfig = ctx.config  # type: ignore[assignment]
    trained = load_trained(ctx.inputs["diffusion"], cfg.device)
    sdf = object_sdf_from_artifact(Path(ctx.inputs["objects"]))
    verts_fn = _hand_vertex_fn(ctx.shared["body"]) if cfg.hand_vertices and "body" in ctx.shared else None
    mcfg = trained.config.model

    def evaluate(data, guidance=None, torch_sdf=None):
        return evaluate_dataset(
            trained,
            data,
            sdf,
            cfg.method,
            cfg.ddim_steps,
            cfg.seed,
            cfg.batch_size,
            cfg.max_windows,
            verts_fn,
            cfg.contact_threshold,
            cfg.zero_division,
            cfg.inpaint,
            guidance,
            torch_sdf,
        )

    results, per_window = {}, {}
    from padhoi.dataset.store import HOIDataStore

    sources = HOIDataStore(ctx.inputs["shards"]).episodes.column("source").to_pylist()
    groups = (  # (row, split, episodes of which source; None = all): unseen real objects apart from unseen sim ones
        ("seen", cfg.seen_split, None),
        ("unseen", cfg.unseen_split, "real"),
        ("unseen_sim", cfg.unseen_split, "sim"),
    )
    for group, split, source in groups:
        data = HOIWindowDataset(
            ctx.inputs["shards"],
            split,
            window=mcfg.window,
            stride=mcfg.window,
            with_contacts=mcfg.use_contacts,
            normalize=False,
            episodes=None if source is None else [i for i, s in enumerate(sources) if s == source],
        )
        scores = evaluate(data)
        results[group] = aggregate(scores)
        results[group]["split"] = split  # type: ignore[assignment]
        per_window[group] = [{"object_id": s.object_id, **s.values, **s.contact.as_dict()} for s in scores]  # type: ignore[attr-defined]
        if group == "seen" and cfg.guidance_rows != "none" and len(data):
            results["guidance"] = _guided_rows(ctx, cfg, evaluate, data, results["seen"], trained)
    results["_setup"] = {
        "method": cfg.method,
        "ddim_steps": cfg.ddim_steps,
        "seed": cfg.seed,  # type: ignore[assignment]
        "p_hand_on": "hand vertices" if verts_fn else "hand joints",
        "conditions": "inpainted" if cfg.inpaint else "model inputs (not inpainted)",
        "guidance": cfg.guidance.model_dump() if "guidance" in results else None,
    }
    (ctx.out_dir / "results.json").write_text(json.dumps(results, indent=2, default=float))
    md = results_markdown({k: v for k, v in results.items() if k in ("seen", "unseen", "unseen_sim")})
    if "guidance" in results:
        md += "\nGuidance: the seen windows again, same seeds, guided at the last "
        md += f"{cfg.guidance.steps} steps (all terms, then each term that can act on this model alone; "
        md += "contact terms need a model with contact channels, object-floor the BPS basis).\n\n"
        md += results_markdown(results["guidance"])  # type: ignore[arg-type]
    (ctx.out_dir / "results.md").write_text(md)
    (ctx.out_dir / "per_window.json").write_text(json.dumps(per_window, default=float))
    figures = {
        f"{g}_{k}": v
        for g in ("seen", "unseen", "unseen_sim")
        for k, v in results[g].items()
        if k in ("windows", "C_F1", "MPJPE", "P_hand", "T_s", "T_e", "T_xy")
    }
    guided = results.get("guidance", {}).get("guided (all terms)")
    if guided:
        figures.update(
            {f"seen_guided_{k}": guided[k] for k in ("C_F1", "P_hand", "FS", "T_xy") if k in guided}
        )
    return figures


DIFFUSION_STAGE = StageSpec(
    name="diffusion",
    schema_version=1,
    config_section="diffusion",
    upstream=("shards",),
    run=run_diffusion,
    description="CHOIS-style text+BPS+waypoint conditioned HOI diffusion (EMA weights, normaliser, loss curve).",
)

EVALUATE_STAGE = StageSpec(
    name="evaluate",
    schema_version=1,
    config_section="evaluate",
    upstream=("diffusion", "shards", "objects"),
    run=run_evaluate,
    shared_sections=("body",),
    description="CHOIS metric table (seen / unseen held-out windows, one fixed-seed sample per window).",
)
