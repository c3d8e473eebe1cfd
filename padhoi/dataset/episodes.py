"""Motion record → dataset episodes: what ``padhoi.dataset.build`` writes into the store, one record at a time.

Owns the objects table of an ``objects`` artifact (``ObjectTable`` / ``load_object_table``: ids, families, splits, BPS
``(M, 1024, 3)`` in catalog order) and its signed distance (``library_sdf``, ``SdfFn``: object frame, m), and the
conversion of one ``MotionRecord``-like record into ``EpisodeData`` (``record_to_episodes``): the record at the
dataset fps, per-frame arrays as in ``padhoi.dataset.build.ARRAY_SPECS`` (global joint rotations as 6D ``(T, 22, 6)``,
joints ``(T, 24, 3)`` m, root and object translation ``(T, 3)`` m, object rotation ``(T, 3, 3)``, contacts ``(T, 4)``
uint8 [l_hand, r_hand, l_foot, r_foot]; canonical diffusion features are computed from these by
``padhoi.dataset.features``), hand contact labels (the record's, else hand SDF below the threshold) and quality labels
(penetration m, task success), cut into pieces of at most ``max_length`` frames. An unusable record (another
skeleton, another fps without ``resample``, no or an unknown object, no rotations, too short) gives no episodes and is
counted in ``counts["skipped_<reason>"]``; a malformed one (bad ``source``, a shape off, no joints and no ``fk``) raises
ValueError.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from padhoi.dataset.configuration_dataset import ShardsConfig
from padhoi.dataset.features import global_rotations
from padhoi.geometry.rotations import matrix_to_rot6d, quat_to_matrix
from padhoi.metrics.frames import world_to_object

SdfFn = Callable[
    [str, np.ndarray], np.ndarray
]  # (object_id, points (..., 3) object frame) -> (...) signed distance


# --------------------------------------------------------------------------- objects
@dataclass
class ObjectTable:
    """Objects of the ``objects`` artifact: ids, families, splits (catalog order), BPS deltas ``(M,1024,3)`` and the
    basis ``(1024,3)`` they were computed with (object frame: basis + delta = a surface point of the centred object),
    None for an artifact without ``bps_basis.npy``."""

    ids: list[str]
    families: list[str]
    splits: list[str]
    bps: np.ndarray
    bps_basis: np.ndarray | None = None

    def index(self, object_id: str) -> int:
        return self.ids.index(object_id)


def load_object_table(objects_dir: str | Path) -> ObjectTable:
    """Read ``catalog.json`` + ``bps.npy`` of an objects artifact (ARCHITECTURE.md contract)."""
    d = Path(objects_dir)
    cat_path, bps_path = d / "catalog.json", d / "bps.npy"
    for p in (cat_path, bps_path):
        if not p.exists():
            raise FileNotFoundError(f"objects artifact {d}: {p.name} is missing; rebuild the objects stage")
    catalog = json.loads(cat_path.read_text())
    entries = catalog["objects"] if isinstance(catalog, dict) else catalog
    bps = np.load(bps_path).astype(np.float32)
    if bps.ndim != 3 or bps.shape[0] != len(entries) or bps.shape[2] != 3:
        raise ValueError(
            f"objects artifact {d}: bps.npy has shape {bps.shape}; expected ({len(entries)}, 1024, 3) "
            "in catalog order"
        )
    basis_path = d / "bps_basis.npy"
    basis = np.load(basis_path, allow_pickle=False).astype(np.float32) if basis_path.exists() else None
    if basis is not None and basis.shape != bps.shape[1:]:
        raise ValueError(
            f"objects artifact {d}: bps_basis.npy has shape {basis.shape}; expected {bps.shape[1:]}"
        )
    return ObjectTable(
        [str(e["object_id"]) for e in entries],
        [str(e.get("family", "")) for e in entries],
        [str(e.get("split", "seen")) for e in entries],
        bps,
        basis,
    )


def library_sdf(objects_dir: str | Path) -> SdfFn | None:
    """Signed distance through ``padhoi.objects.load_library`` (None while that module is absent)."""
    try:
        from padhoi.objects import load_library
    except ImportError:
        return None
    lib = load_library(objects_dir)

    def sdf(object_id: str, points: np.ndarray) -> np.ndarray:
        return np.asarray(lib[object_id].sdf(points), dtype=np.float64)

    return sdf


# --------------------------------------------------------------------------- records -> episodes
@dataclass
class EpisodeData:
    """One episode ready for the store: per-frame arrays (``padhoi.dataset.build.ARRAY_SPECS``) + manifest fields."""

    arrays: dict[str, np.ndarray]
    row: dict[str, Any]


def record_field(rec: Any, name: str, default: Any = None) -> Any:
    """``rec.<name>`` of a record object or ``rec[name]`` of a mapping record, else ``default``."""
    return getattr(rec, name, default) if not isinstance(rec, Mapping) else rec.get(name, default)


def record_to_episodes(
    rec: Any,
    upstream_stage: str,
    upstream_key: str,
    objects: ObjectTable,
    config: ShardsConfig,
    sdf: SdfFn | None,
    fk: Callable[[Any], np.ndarray] | None,
    counts: Counter,
) -> list[EpisodeData]:
    """Turn one ``MotionRecord`` into store episodes (several when cut by ``max_length``); a record
    that cannot be used returns ``[]`` and increments ``counts["skipped_<reason>"]``."""
    usable = _usable_record(rec, objects, config, counts)
    if usable is None:
        return []
    rec, root_trans = usable
    obj_id = record_field(rec, "obj_id")
    t = len(root_trans)
    grot, joints, obj_trans, obj_rot = _body_and_object(rec, t, fk, counts)
    hand_c, phi = _hand_contacts(rec, obj_id, joints, obj_trans, obj_rot, sdf, config, counts)
    contact4 = np.zeros((t, 4), dtype=np.uint8)
    contact4[:, :2] = hand_c
    pen, success = _quality_labels(rec, phi)
    source = str(record_field(rec, "source", "real"))
    if source not in ("real", "sim"):
        raise ValueError(f"record {record_field(rec, 'name')!r}: source {source!r} must be 'real' or 'sim'")
    arrays_full = {
        "obj_trans": obj_trans.astype(np.float32),
        "obj_rot": obj_rot.astype(np.float32),
        "joints": joints.astype(np.float32),
        "rot6d": matrix_to_rot6d(grot).astype(np.float32),
        "root_trans": root_trans.astype(np.float32),
        "contacts": contact4,
    }
    fam = objects.families[objects.index(obj_id)]
    osplit = objects.splits[objects.index(obj_id)]
    step = config.max_length or t
    out = []
    for piece, s in enumerate(range(0, t, step)):
        e = min(s + step, t)
        if e - s < config.min_length:
            counts["skipped_short_piece"] += 1
            continue
        arrays = {k: v[s:e] for k, v in arrays_full.items()}
        name = str(record_field(rec, "name", ""))
        row = {
            "episode_id": f"{source}:{name}" + (f"#{piece}" if step < t else ""),
            "name": name,
            "source": source,
            "task": str(record_field(rec, "task", "") or ""),
            "object_id": str(obj_id),
            "object_family": fam,
            "object_split": osplit,
            "text": str(record_field(rec, "text", "") or ""),
            "length": e - s,
            "fps": float(record_field(rec, "fps", config.fps)),
            "piece": piece if step < t else 0,
            "upstream_stage": upstream_stage,
            "upstream_key": upstream_key,
            "penetration_m": None if pen is None else float(pen),
            "contact_ratio": float(hand_c[s:e].any(-1).mean()),
            "success": None if success is None else bool(success),
            "declared_split": str(
                (record_field(rec, "meta", None) or {}).get("split", "auto")
            ),  # not stored: splits.json
        }
        out.append(EpisodeData(arrays, row))
    return out


def _usable_record(
    rec: Any, objects: ObjectTable, config: ShardsConfig, counts: Counter
) -> tuple[Any, np.ndarray] | None:
    """The record at ``config.fps`` (resampled when it has another rate: ``counts["resampled_fps"]``) and its
    ``root_trans (T, 3)`` (m, float64); None when it cannot be used, with ``counts["skipped_<reason>"]``
    incremented: not smpl22, another fps and no ``resample``, no or an unknown object, no rotations, or shorter than
    ``config.min_length`` frames."""
    if record_field(rec, "skeleton", "smpl22") != "smpl22":
        counts["skipped_skeleton"] += 1
        return None
    if abs(float(record_field(rec, "fps", config.fps)) - config.fps) > 1e-6:
        if not hasattr(rec, "resample"):
            counts["skipped_fps"] += 1
            return None
        rec = rec.resample(config.fps)  # MotionRecord.resample: lerp positions, slerp rotations
        counts["resampled_fps"] += 1
    obj_id = record_field(rec, "obj_id")
    if obj_id is None or record_field(rec, "obj_trans") is None or record_field(rec, "obj_rot") is None:
        counts["skipped_no_object"] += 1
        return None
    if obj_id not in objects.ids:
        counts["skipped_unknown_object"] += 1
        return None
    if record_field(rec, "root_rot") is None or record_field(rec, "local_rot") is None:
        counts["skipped_no_rotations"] += 1
        return None
    root_trans = np.asarray(record_field(rec, "root_trans"), dtype=np.float64)
    if len(root_trans) < config.min_length:
        counts["skipped_short"] += 1
        return None
    return rec, root_trans


def _body_and_object(
    rec: Any, t: int, fk: Callable[[Any], np.ndarray] | None, counts: Counter
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Float64 per-frame arrays of a usable record of ``t`` frames: global joint rotations ``(T, 22, 3, 3)``, joints
    ``(T, 24, 3)`` (m; by ``fk`` when the record has none: ``counts["fk_computed"]``), object translation ``(T, 3)``
    (m) and rotation ``(T, 3, 3)``. Raises ValueError when joints cannot be had or a shape is off."""
    root_m = quat_to_matrix(np.asarray(record_field(rec, "root_rot"), dtype=np.float64))
    local_m = quat_to_matrix(np.asarray(record_field(rec, "local_rot"), dtype=np.float64))
    grot = global_rotations(root_m, local_m)
    joints = record_field(rec, "joints")
    if joints is None:
        if fk is None:
            raise ValueError(
                f"record {record_field(rec, 'name')!r} has no joints and no body model was given "
                "(declare the shared 'body' section)"
            )
        joints = fk(rec)
        counts["fk_computed"] += 1
    joints = np.asarray(joints, dtype=np.float64)
    obj_trans = np.asarray(record_field(rec, "obj_trans"), dtype=np.float64).reshape(t, 3)
    obj_rot = quat_to_matrix(np.asarray(record_field(rec, "obj_rot"), dtype=np.float64))
    for name, arr, shape in (
        ("joints", joints, (t, 24, 3)),
        ("obj_rot", obj_rot, (t, 3, 3)),
        ("local_rot", local_m, (t, 21, 3, 3)),
    ):
        if arr.shape != shape:
            raise ValueError(
                f"record {record_field(rec, 'name')!r}: {name} has shape {arr.shape}; expected {shape}"
            )
    return grot, joints, obj_trans, obj_rot


def _hand_contacts(
    rec: Any,
    obj_id: str,
    joints: np.ndarray,
    obj_trans: np.ndarray,
    obj_rot: np.ndarray,
    sdf: SdfFn | None,
    config: ShardsConfig,
    counts: Counter,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Hand contact labels ``(T, 2)`` bool [left, right] and the hand joints' signed distances to the object
    ``(T, 2)`` (m, object frame; None without ``sdf``). The record's own contacts when it has them, else hand distance
    below ``config.contact_threshold_m`` (``counts["contacts_from_sdf"]``), else none (``counts["contacts_missing"]``)."""
    t = len(joints)
    contacts = record_field(rec, "contacts")
    phi = None
    if sdf is not None:
        hands = joints[:, 22:24]  # (T, 2, 3) [left, right]
        local = world_to_object(hands, obj_trans, obj_rot)  # (T, 2, 3) object frame
        phi = sdf(obj_id, local)  # (T, 2)
    if contacts is None:
        if phi is None:
            counts["contacts_missing"] += 1
            hand_c = np.zeros((t, 2), dtype=bool)
        else:
            hand_c = phi < config.contact_threshold_m
            counts["contacts_from_sdf"] += 1
    else:
        hand_c = np.asarray(contacts, dtype=bool).reshape(t, 2)
    return hand_c, phi


def _quality_labels(rec: Any, phi: np.ndarray | None) -> tuple[Any, Any]:
    """Penetration (m) and task success of a record: its ``meta["penetration"]`` / ``meta["success"]`` (or those in
    ``meta["figures"]``; success also the record's ``success``), else for penetration the mean over frames and hands
    of max(-``phi``, 0) from the hand distances ``phi (T, 2)`` (m); None when unknown."""
    meta = record_field(rec, "meta", None) or {}
    figs = meta.get("figures") if isinstance(meta.get("figures"), dict) else {}
    pen = meta.get("penetration", figs.get("penetration"))
    if pen is None and phi is not None:
        pen = float(np.maximum(-phi, 0.0).mean())
    success = meta.get("success", figs.get("success", record_field(rec, "success", None)))
    return pen, success
