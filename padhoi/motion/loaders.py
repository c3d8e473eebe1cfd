"""Motion-source registry -> ``MotionRecord`` (Z-up, metres, wxyz, resampled to the source's fps, default 30).

Registry: ``LOADERS[kind]`` (kind in deepmimic | omomo | omomo_demo | climb_demo | amass); use
:func:`load_source` (one ``MotionSourceConfig``) or :func:`list_clips`. Every loader raises
``MotionRecordError`` naming the file and what is wrong for malformed input, and for implausible input
(``padhoi.motion.record.check_plausible``: non-finite values, |position| >= 1000 m, fps outside [1, 1000],
more than 1e6 frames or an hour). Files are read as data only: JSON, ``np.load`` without pickle,
``torch.load(weights_only=True)`` and, for OMOMO joblib, the restricted unpickler of ``padhoi.safe_load``.

Formats: DeepMimic (``padhoi.motion.deepmimic_loader``), holosoma's OMOMO demo and climb demo
(``padhoi.motion.holosoma_loaders``), OMOMO joblib and AMASS (``padhoi.motion.smpl_param_loaders``); installed data
locations in ``padhoi.motion.source_common``.
"""

from __future__ import annotations

import fnmatch
from collections.abc import Callable
from pathlib import Path

from padhoi.motion.configuration_motion import MotionSourceConfig
from padhoi.motion.deepmimic_loader import load_deepmimic_file
from padhoi.motion.holosoma_loaders import load_climb_file, load_omomo_demo_file
from padhoi.motion.record import MotionRecord, MotionRecordError
from padhoi.motion.smpl_param_loaders import load_amass_npz, load_omomo_joblib
from padhoi.motion.source_common import deepmimic_default_dir, holosoma_demo_dir


# --------------------------------------------------------------------------- registry
def _select(names: list[str], src: MotionSourceConfig) -> list[str]:
    if src.clips is not None:
        unknown = [c for c in src.clips if c not in names]
        if unknown:
            raise MotionRecordError(
                f"motions.sources[{src.name}].clips: unknown clips {unknown}; available: {names[:40]}"
            )
        return list(src.clips)
    if src.glob is not None:
        sel = [n for n in names if fnmatch.fnmatch(n, src.glob)]
        if not sel:
            raise MotionRecordError(
                f"motions.sources[{src.name}].glob={src.glob!r} matches no clip; available: {names[:40]}"
            )
        return sel
    return names


def _clip_files(src: MotionSourceConfig) -> dict[str, Path]:
    if src.kind == "deepmimic":
        d = Path(src.path) if src.path else deepmimic_default_dir()
        files = sorted(d.glob("humanoid3d_*.txt")) if d.is_dir() else [d]
        return {f.stem.replace("humanoid3d_", ""): f for f in files}
    if src.kind == "omomo_demo":
        d = Path(src.path) if src.path else holosoma_demo_dir() / "OMOMO_new"
        files = sorted(d.glob("*.pt")) if d.is_dir() else [d]
        return {f.stem: f for f in files}
    if src.kind == "climb_demo":
        d = Path(src.path) if src.path else holosoma_demo_dir() / "climb"
        files = sorted(d.glob("*/*_joint_positions_*.npy")) if d.is_dir() else [d]
        return {f.parent.name if d.is_dir() else f.stem: f for f in files}
    if src.kind == "amass":
        d = Path(src.path)  # type: ignore[arg-type]
        files = sorted(d.rglob("*.npz")) if d.is_dir() else [d]
        return {str(f.relative_to(d).with_suffix("")) if d.is_dir() else f.stem: f for f in files}
    raise MotionRecordError(f"no clip files for kind {src.kind!r}")


def source_files(src: MotionSourceConfig) -> list[Path]:
    """Every file a source reads (for the artifact key's input fingerprints)."""
    if src.kind == "omomo":
        return [Path(src.path)] if src.path else []  # type: ignore[arg-type]
    return [f for f in _clip_files(src).values() if f.exists()]


def list_clips(src: MotionSourceConfig) -> list[str]:
    """Clip names the source offers (before clips/glob selection)."""
    if src.kind == "omomo":
        return [r.name for r in load_omomo_joblib(src.path)]  # type: ignore[arg-type]
    files = _clip_files(src)
    if not files or not all(f.exists() for f in files.values()):
        raise MotionRecordError(
            f"motions.sources[{src.name}]: no {src.kind} clip files at {src.path or 'the installed default'}"
        )
    return sorted(files)


def _finish(rec: MotionRecord, src: MotionSourceConfig) -> MotionRecord:
    if abs(rec.fps - src.fps) > 1e-6:
        rec = rec.resample(src.fps)
    if src.max_frames is not None and rec.num_frames > src.max_frames:
        rec = rec.trim(0, src.max_frames)
    meta = dict(rec.meta)
    meta["source_name"] = src.name
    meta["clip"] = rec.name
    changes = {"name": f"{src.name}/{rec.name}", "meta": meta}
    if src.text is not None:
        changes["text"] = src.text
    if src.task:
        changes["task"] = src.task
    return rec.replace(**changes)


def _load_files(src, body, fn: Callable[..., MotionRecord]) -> list[MotionRecord]:
    files = _clip_files(src)
    names = _select(sorted(files), src)
    return [fn(files[n], n, body) for n in names]


OMOMO_HELP = (
    "OMOMO is the user's download (its licence forbids redistribution): get the release's "
    "train_diffusion_manip_seq_joints24.p / test_diffusion_manip_seq_joints24.p and captured_objects/ "
    "(docs/conventions.md#omomo-joblib-format) and point motions.sources[].path at them"
)


def _load_omomo_source(src: MotionSourceConfig) -> list[MotionRecord]:
    if not Path(str(src.path)).is_file():
        raise MotionRecordError(
            f"motions.sources[{src.name}].path = {src.path!r} is not a file. {OMOMO_HELP}"
        )
    recs = load_omomo_joblib(src.path)  # type: ignore[arg-type]
    keep = set(_select([r.name for r in recs], src))
    return [r for r in recs if r.name in keep]


LOADERS: dict[str, Callable[[MotionSourceConfig, object], list[MotionRecord]]] = {
    "deepmimic": lambda s, b: _load_files(s, b, lambda f, n, _: load_deepmimic_file(f, fps=s.fps, name=n)),
    "omomo_demo": lambda s, b: _load_files(s, b, lambda f, n, _: load_omomo_demo_file(f, name=n)),
    "climb_demo": lambda s, b: _load_files(s, b, lambda f, n, _: load_climb_file(f, name=n)),
    "amass": lambda s, b: _load_files(s, b, lambda f, n, body: load_amass_npz(f, body=body, name=n)),
    "omomo": lambda s, b: _load_omomo_source(s),
}


def load_source(src: MotionSourceConfig, body=None) -> list[MotionRecord]:
    """Load, resample (to ``src.fps``), truncate and name (``'<source>/<clip>'``) every selected clip."""
    if src.kind not in LOADERS:
        raise MotionRecordError(
            f"motions.sources[{src.name}].kind={src.kind!r}: unknown; use one of {sorted(LOADERS)}"
        )
    return [_finish(r, src) for r in LOADERS[src.kind](src, body)]


__all__ = ["LOADERS", "list_clips", "load_source", "source_files"]
