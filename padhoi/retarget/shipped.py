"""Shipped coarse retargeter (``padhoi/assets/retargeter/``): reuse a longer-trained model when it was
trained by exactly this recipe on exactly this data, train otherwise.

Asset layout: ``model.pt`` (``save_model`` bundle), ``loss_curve.json``, ``manifest.json``
(``config`` = the ``retargeter`` section it was trained with, ``config_hash``, ``data_fingerprint``,
``steps``, training data, training command, held-out MPJPE, wall time, date).

Match rule: ``config_hash(cfg)`` = sha256 of the section without bookkeeping fields (checkpoint and
log cadence, thread count, checkpoint folder, the shipped switches), *with* ``steps``;
``data_fingerprint`` = sha256 of the training clips (names + rotations + root translation, rounded
to 1e-5) + the body model choice + ``HUMANOID_FEATURE_VERSION`` (the feature convention); both must equal the manifest's. The fitted β is compared with a
tolerance instead (``BETAS_ATOL``; a hash of rounded values would flip on float noise that crosses a
rounding boundary, and a fresh machine would then retrain for minutes). The asset files' contents join the stage key
(``StageSpec.external_inputs``), so re-shipping recomputes the stage.
"""

from __future__ import annotations

import hashlib
import json
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from padhoi.retarget.configuration_retarget import RetargeterTrainConfig

ASSET_DIR = Path(__file__).resolve().parent.parent / "assets" / "retargeter"
SHIPPED_FILES = ("model.pt", "manifest.json", "loss_curve.json")
BETAS_ATOL = 2e-3  # max |Δβ| between the fitted shape and the shipped model's (shape units)
_BOOKKEEPING = (
    "checkpoint_every",
    "log_every",
    "checkpoint_dir",
    "num_threads",
    "use_shipped",
    "shipped_dir",
)


def shipped_dir(cfg: RetargeterTrainConfig) -> Path:
    return Path(cfg.shipped_dir) if cfg.shipped_dir else ASSET_DIR


def config_hash(cfg: RetargeterTrainConfig) -> str:
    """sha256 (16 hex) of the training recipe: the section minus bookkeeping fields, steps included."""
    d = cfg.model_dump(mode="json")
    for k in _BOOKKEEPING:
        d.pop(k, None)
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def data_fingerprint(train_records: list[Any], body_config: Any | None) -> str:
    """sha256 (16 hex) of the training clips and the body model choice (see module docstring)."""
    from padhoi.body.humanoid import HUMANOID_FEATURE_VERSION

    h = hashlib.sha256(f"features-v{HUMANOID_FEATURE_VERSION}|".encode())
    for r in sorted(train_records, key=lambda r: r.name):
        h.update(r.name.encode())
        for a in (r.root_rot, r.local_rot, r.root_trans):
            h.update(np.round(np.asarray(a, np.float64), 5).tobytes())
    if body_config is not None:
        d = body_config.model_dump(mode="json")
        d.pop("cache_dir", None)
        h.update(json.dumps(d, sort_keys=True).encode())
    return h.hexdigest()[:16]


def shipped_files(cfg: RetargeterTrainConfig) -> list[Path]:
    """External inputs of the retargeter stage: the asset files when ``use_shipped`` (else none)."""
    if not cfg.use_shipped:
        return []
    root = shipped_dir(cfg)
    return [root / f for f in SHIPPED_FILES if (root / f).exists()]


def match_shipped(cfg: RetargeterTrainConfig, fingerprint: str, betas: np.ndarray) -> tuple[Path | None, str]:
    """``(asset folder, "match")`` when the shipped model fits ``cfg``, the data and the fitted ``betas``, else
    ``(None, reason)``."""
    if not cfg.use_shipped:
        return None, "use_shipped is false"
    root = shipped_dir(cfg)
    missing = [f for f in SHIPPED_FILES if not (root / f).exists()]
    if missing:
        return None, f"{root} lacks {missing}"
    man = json.loads((root / "manifest.json").read_text())
    if man.get("config_hash") != config_hash(cfg):
        return (
            None,
            f"config hash {config_hash(cfg)} != shipped {man.get('config_hash')} (the retargeter section differs)",
        )
    if man.get("data_fingerprint") != fingerprint:
        return None, f"training data fingerprint {fingerprint} != shipped {man.get('data_fingerprint')}"
    shipped_betas = np.asarray(man.get("betas", []), np.float64)
    betas = np.asarray(betas, np.float64).reshape(-1)
    if shipped_betas.shape != betas.shape:
        return None, f"fitted betas have shape {betas.shape}, the shipped model's {shipped_betas.shape}"
    diff = float(np.abs(shipped_betas - betas).max()) if betas.size else 0.0
    if diff > BETAS_ATOL:
        return None, f"fitted betas differ from the shipped model's by {diff:.2e} > {BETAS_ATOL:.0e}"
    return root, "match"


def write_shipped(
    model_pt: Path,
    loss_curve: list[dict[str, float]],
    dst: Path,
    cfg: RetargeterTrainConfig,
    fingerprint: str,
    betas: np.ndarray,
    extra: dict[str, Any],
) -> dict[str, Any]:
    """Write the asset folder ``dst`` from a ``model.pt`` bundle; returns the manifest."""
    import shutil

    dst.mkdir(parents=True, exist_ok=True)
    shutil.copy2(model_pt, dst / "model.pt")
    (dst / "loss_curve.json").write_text(json.dumps(loss_curve))
    manifest = {
        "format": "padhoi.retarget.coarse",
        "config": cfg.model_dump(mode="json"),
        "config_hash": config_hash(cfg),
        "data_fingerprint": fingerprint,
        "betas": np.asarray(betas, np.float64).reshape(-1).tolist(),
        "steps": cfg.steps,
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        **extra,
    }
    (dst / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return manifest


def train_and_ship(
    root_config: Any,
    motions_dir: Path,
    body_shape_dir: Path,
    dst: Path,
    eval_every: int = 500,
    command: str = "",
    progress=print,
) -> dict[str, Any]:
    """Train the ``root_config.retargeter`` recipe on the motions/body_shape artifacts in ``eval_every``-step
    blocks (each block resumes the previous one's checkpoint; held-out MPJPE after each) and ship the final model."""
    import time

    import torch

    from padhoi.body.kinematic import load_body_model
    from padhoi.motion.record import read_records
    from padhoi.retarget.apply import coarse_retarget
    from padhoi.retarget.modeling_retarget import save_model, train_retargeter
    from padhoi.retarget.paired import augment, build_pairs, clip_from_record, humanoid_playback
    from padhoi.retarget.shape import load_shape
    from padhoi.retarget.stage import holdout_split

    cfg: RetargeterTrainConfig = root_config.retargeter
    torch.set_num_threads(cfg.num_threads)
    body = load_body_model(root_config.body)
    betas, offset = load_shape(body_shape_dir)
    rec_dir = motions_dir / "records" if (motions_dir / "records").is_dir() else motions_dir
    train, held = holdout_split(read_records(rec_dir), cfg.holdout_clips)
    pairs = build_pairs(augment(train, cfg.augmentation), body, betas)
    plays = [(clip_from_record(r), humanoid_playback(clip_from_record(r), body, betas)) for r in held]
    ck = dst.parent / f".{dst.name}_checkpoints"
    curve_eval, t0, res = [], time.perf_counter(), None
    for s in list(range(eval_every, cfg.steps, eval_every)) + [cfg.steps]:
        res = train_retargeter(
            pairs, body, betas, cfg.model_copy(update={"steps": s}), ck, resume_extra={"ship": 1}
        )
        errs = []
        for clip, (joints, _, pos, quat) in plays:
            j = coarse_retarget(res.model, body, betas, offset, pos, quat, clip.fps).joints.numpy()
            errs.append(
                float(np.linalg.norm((j - j[:, :1]) - (joints - joints[:, :1]), axis=-1).mean() * 100)
            )
        curve_eval.append(
            {
                "step": s,
                "heldout_mpjpe_cm": float(np.mean(errs)) if errs else None,
                "wall_s": time.perf_counter() - t0,
            }
        )
        progress(curve_eval[-1])
    tmp = dst.parent / f".{dst.name}_model.pt"
    save_model(res.model, tmp, betas, offset)
    extra = {
        "training_data": {
            "train_clips": [r.name for r in train],
            "held_out": [r.name for r in held],
            "augmented_clips": len(pairs),
            "train_frames": pairs.frames,
        },
        "heldout_mpjpe_cm": curve_eval[-1]["heldout_mpjpe_cm"],
        "heldout_curve": curve_eval,
        "train_wall_s": curve_eval[-1]["wall_s"],
        "command": command,
    }
    man = write_shipped(
        tmp, res.loss_curve, dst, cfg, data_fingerprint(train, root_config.body), betas, extra
    )
    tmp.unlink()
    return man
