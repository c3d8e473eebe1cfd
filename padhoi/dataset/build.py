"""Build the hybrid HOI dataset from motion records (real clips + refined sim episodes) and objects.

``episodes.parquet`` columns (one row per episode, in store order; see ``EPISODE_SCHEMA``):

==================  =========  ==================================================================
episode             int64      index in the store (row order = ``episode_ends`` order)
episode_id          string     ``"<source>:<record name>"`` (+ ``"#<piece>"`` when cut by max_length)
name                string     record name
source              string     ``"real"`` | ``"sim"``
task                string     carry / sit / climb / … (record ``task``; ``""`` when unknown)
object_id           string     object id (key of objects.npz / the objects library)
object_family       string     box / table / chair / platform / … (``""`` when unknown)
object_split        string     library split of the object: ``"seen"`` | ``"unseen"``
split               string     ``train`` | ``val`` | ``test_unseen`` | ``unused`` (padhoi.dataset.splits)
text                string     text prompt
text_id             int32      index into texts.json
length              int64      frames
start_frame         int64      first frame in the concatenated store arrays
fps                 float64    frames per second
piece               int32      0.. when a long record was cut, else 0
upstream_stage      string     artifact the record came from (``motions`` | ``refine`` | ``retarget``)
upstream_key        string     that artifact's key (``""`` when unknown)
penetration_m       float64    record ``meta["penetration"]`` when the producer measured it, else the
                               mean over frames and hands of max(-SDF(hand joint), 0) (m); null if no SDF
contact_ratio       float64    fraction of frames with either hand in contact
success             bool       simulator task success (null for real clips)
==================  =========  ==================================================================
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from padhoi.dataset.configuration_dataset import ShardsConfig
from padhoi.dataset.features import (
    FEATURE_DIM_WITH_CONTACTS,
    canonicalize_window,
    global_rotations,
    sequence_to_features,
)
from padhoi.dataset.splits import SplitResult, make_splits
from padhoi.dataset.store import (
    EPISODES_FILE,
    HOI_SCHEMA,
    HOI_SCHEMA_VERSION,
    OBJECTS_FILE,
    SPLITS_FILE,
    STATS_FILE,
    STORE_DIR,
    TEXTS_FILE,
    window_starts,
)
from padhoi.geometry.rotations import matrix_to_rot6d, quat_to_matrix
from padhoi.progress import progress_bar
from storage.episodic import ArraySpec, EpisodeStoreWriter
from storage.tables import write_parquet

EPISODE_SCHEMA = pa.schema(
    [
        ("episode", pa.int64()),
        ("episode_id", pa.string()),
        ("name", pa.string()),
        ("source", pa.string()),
        ("task", pa.string()),
        ("object_id", pa.string()),
        ("object_family", pa.string()),
        ("object_split", pa.string()),
        ("split", pa.string()),
        ("text", pa.string()),
        ("text_id", pa.int32()),
        ("length", pa.int64()),
        ("start_frame", pa.int64()),
        ("fps", pa.float64()),
        ("piece", pa.int32()),
        ("upstream_stage", pa.string()),
        ("upstream_key", pa.string()),
        ("penetration_m", pa.float64()),
        ("contact_ratio", pa.float64()),
        ("success", pa.bool_()),
    ]
)
EPISODE_COLUMNS = tuple(EPISODE_SCHEMA.names)

ARRAY_SPECS: dict[str, ArraySpec] = {
    "obj_trans": ArraySpec((3,)),
    "obj_rot": ArraySpec((3, 3)),
    "joints": ArraySpec((24, 3)),
    "rot6d": ArraySpec((22, 6)),
    "root_trans": ArraySpec((3,)),
    "contacts": ArraySpec((4,), "uint8"),
}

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
    """One episode ready for the store: per-frame arrays (``ARRAY_SPECS``) + manifest fields."""

    arrays: dict[str, np.ndarray]
    row: dict[str, Any]


def _get(rec: Any, name: str, default: Any = None) -> Any:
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
    obj_id = _get(rec, "obj_id")
    t = len(root_trans)
    grot, joints, obj_trans, obj_rot = _body_and_object(rec, t, fk, counts)
    hand_c, phi = _hand_contacts(rec, obj_id, joints, obj_trans, obj_rot, sdf, config, counts)
    contact4 = np.zeros((t, 4), dtype=np.uint8)
    contact4[:, :2] = hand_c
    pen, success = _quality_labels(rec, phi)
    source = str(_get(rec, "source", "real"))
    if source not in ("real", "sim"):
        raise ValueError(f"record {_get(rec, 'name')!r}: source {source!r} must be 'real' or 'sim'")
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
        name = str(_get(rec, "name", ""))
        row = {
            "episode_id": f"{source}:{name}" + (f"#{piece}" if step < t else ""),
            "name": name,
            "source": source,
            "task": str(_get(rec, "task", "") or ""),
            "object_id": str(obj_id),
            "object_family": fam,
            "object_split": osplit,
            "text": str(_get(rec, "text", "") or ""),
            "length": e - s,
            "fps": float(_get(rec, "fps", config.fps)),
            "piece": piece if step < t else 0,
            "upstream_stage": upstream_stage,
            "upstream_key": upstream_key,
            "penetration_m": None if pen is None else float(pen),
            "contact_ratio": float(hand_c[s:e].any(-1).mean()),
            "success": None if success is None else bool(success),
            "declared_split": str(
                (_get(rec, "meta", None) or {}).get("split", "auto")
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
    if _get(rec, "skeleton", "smpl22") != "smpl22":
        counts["skipped_skeleton"] += 1
        return None
    if abs(float(_get(rec, "fps", config.fps)) - config.fps) > 1e-6:
        if not hasattr(rec, "resample"):
            counts["skipped_fps"] += 1
            return None
        rec = rec.resample(config.fps)  # MotionRecord.resample: lerp positions, slerp rotations
        counts["resampled_fps"] += 1
    obj_id = _get(rec, "obj_id")
    if obj_id is None or _get(rec, "obj_trans") is None or _get(rec, "obj_rot") is None:
        counts["skipped_no_object"] += 1
        return None
    if obj_id not in objects.ids:
        counts["skipped_unknown_object"] += 1
        return None
    if _get(rec, "root_rot") is None or _get(rec, "local_rot") is None:
        counts["skipped_no_rotations"] += 1
        return None
    root_trans = np.asarray(_get(rec, "root_trans"), dtype=np.float64)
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
    root_m = quat_to_matrix(np.asarray(_get(rec, "root_rot"), dtype=np.float64))
    local_m = quat_to_matrix(np.asarray(_get(rec, "local_rot"), dtype=np.float64))
    grot = global_rotations(root_m, local_m)
    joints = _get(rec, "joints")
    if joints is None:
        if fk is None:
            raise ValueError(
                f"record {_get(rec, 'name')!r} has no joints and no body model was given "
                "(declare the shared 'body' section)"
            )
        joints = fk(rec)
        counts["fk_computed"] += 1
    joints = np.asarray(joints, dtype=np.float64)
    obj_trans = np.asarray(_get(rec, "obj_trans"), dtype=np.float64).reshape(t, 3)
    obj_rot = quat_to_matrix(np.asarray(_get(rec, "obj_rot"), dtype=np.float64))
    for name, arr, shape in (
        ("joints", joints, (t, 24, 3)),
        ("obj_rot", obj_rot, (t, 3, 3)),
        ("local_rot", local_m, (t, 21, 3, 3)),
    ):
        if arr.shape != shape:
            raise ValueError(f"record {_get(rec, 'name')!r}: {name} has shape {arr.shape}; expected {shape}")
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
    contacts = _get(rec, "contacts")
    phi = None
    if sdf is not None:
        hands = joints[:, 22:24]  # (T, 2, 3) [left, right]
        local = np.einsum("tji,tkj->tki", obj_rot, hands - obj_trans[:, None])  # R^T (p - t)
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
    meta = _get(rec, "meta", None) or {}
    figs = meta.get("figures") if isinstance(meta.get("figures"), dict) else {}
    pen = meta.get("penetration", figs.get("penetration"))
    if pen is None and phi is not None:
        pen = float(np.maximum(-phi, 0.0).mean())
    success = meta.get("success", figs.get("success", _get(rec, "success", None)))
    return pen, success


# --------------------------------------------------------------------------- stats
def training_stats(
    features_of: Callable[[int], np.ndarray],
    episodes: Sequence[int],
    window: int,
    stride: int,
    std_floor: float,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Mean/std ``(220,)`` over the valid frames of canonicalised windows of ``episodes``
    (``features_of(i)`` → world ``(T, 220)``); returns ``(mean, std, frames counted)``."""
    d = FEATURE_DIM_WITH_CONTACTS
    s1, s2, n = np.zeros(d), np.zeros(d), 0
    for i in episodes:
        f = features_of(i)
        for s in window_starts(len(f), window, stride):
            w, _ = canonicalize_window(f[s : s + window].astype(np.float64))
            s1 += w.sum(0)
            s2 += (w * w).sum(0)
            n += len(w)
    if n == 0:
        return np.zeros(d, np.float32), np.ones(d, np.float32), 0
    mean = s1 / n
    std = np.sqrt(np.maximum(s2 / n - mean * mean, 0.0))
    return mean.astype(np.float32), np.maximum(std, std_floor).astype(np.float32), n


# --------------------------------------------------------------------------- writing
def _write_shard_worker(staging_url: str, index: int, blocks: dict[str, np.ndarray]) -> int:
    EpisodeStoreWriter.attach(staging_url).write_shard(index, blocks)
    return index


def _shard_blocks(
    writer: EpisodeStoreWriter, episodes: Sequence[EpisodeData], k: int
) -> dict[str, np.ndarray]:
    pieces = writer.shard_pieces(k)
    return {n: np.concatenate([episodes[e].arrays[n][a:b] for e, a, b in pieces], 0) for n in ARRAY_SPECS}


def write_store(
    url: str | Path,
    episodes: Sequence[EpisodeData],
    config: ShardsConfig,
    attrs: Mapping[str, Any],
    progress: bool = False,
) -> str:
    """Write the episodes' arrays into a committed episode store (``config.writers`` spawn processes,
    each owning whole shards)."""
    writer = EpisodeStoreWriter.create(
        url,
        ARRAY_SPECS,
        [len(e.arrays["joints"]) for e in episodes],
        schema=HOI_SCHEMA,
        schema_version=HOI_SCHEMA_VERSION,
        chunk_frames=config.chunk_frames,
        shard_frames=config.shard_frames,
        attrs=dict(attrs),
        overwrite=True,
        compression_level=config.compression_level,
    )
    try:
        if config.writers > 1 and writer.n_shards > 1:
            ctx = mp.get_context("spawn")
            with ProcessPoolExecutor(
                max_workers=min(config.writers, writer.n_shards), mp_context=ctx
            ) as pool:
                futs = [
                    pool.submit(
                        _write_shard_worker, writer.staging_url, k, _shard_blocks(writer, episodes, k)
                    )
                    for k in range(writer.n_shards)
                ]
                for f in progress_bar(futs, enabled=progress, desc="shards"):
                    f.result()
        else:
            for k in progress_bar(range(writer.n_shards), enabled=progress, desc="shards"):
                writer.write_shard(k, _shard_blocks(writer, episodes, k))
        return writer.commit()
    except BaseException:
        writer.abort()
        raise


def build_dataset(
    sources: Sequence[tuple[str, str, Sequence[Any]]],
    objects_dir: str | Path,
    out_dir: str | Path,
    config: ShardsConfig,
    fk: Callable[[Any], np.ndarray] | None = None,
    progress: Callable[[float, str], None] | None = None,
    sdf: SdfFn | None | str = "library",
) -> dict[str, Any]:
    """Write a dataset folder (layout: ``padhoi.dataset.store``) and return its figures.

    ``sources``: ``(upstream_stage, upstream_key, records)`` triples, e.g. ``("motions", key, real)``
    and ``("refine", key, sim)``; records are ``MotionRecord``-like. ``fk(record) -> (T, 24, 3)``
    computes joints for records without them. ``sdf``: "library" (padhoi.objects), a callable, or None.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = progress or (lambda f, m="": None)
    objects = load_object_table(objects_dir)
    sdf_fn = library_sdf(objects_dir) if sdf == "library" else sdf
    counts: Counter = Counter()
    episodes = _collect_episodes(sources, objects, config, sdf_fn, fk, counts, report)
    _make_episode_ids_unique(episodes)
    split_res, texts, frames = _index_episodes(episodes, objects, config)

    report(0.55, "writing store")
    attrs = {
        "fps": config.fps,
        "feature_dim": FEATURE_DIM_WITH_CONTACTS,
        "contacts": ["l_hand", "r_hand", "l_foot", "r_foot"],
    }
    write_store(out / STORE_DIR, episodes, config, attrs)
    report(0.8, "manifest + stats")
    _write_tables(out, episodes, objects, texts, split_res.splits)
    n_stat = _write_training_stats(out, episodes, split_res.splits["train"], config)
    report(1.0, "done")
    return _dataset_figures(episodes, frames, len(texts), n_stat, counts, split_res.figures)


def _collect_episodes(
    sources: Sequence[tuple[str, str, Sequence[Any]]],
    objects: ObjectTable,
    config: ShardsConfig,
    sdf: SdfFn | None,
    fk: Callable[[Any], np.ndarray] | None,
    counts: Counter,
    report: Callable[..., None],
) -> list[EpisodeData]:
    """Every usable record's episodes, in source order (sim / real records left out when ``config`` disables
    them); counts ``records_<stage>`` per source and reports progress 0–0.5."""
    episodes: list[EpisodeData] = []
    total = sum(len(r) for _, _, r in sources) or 1
    done = 0
    for stage_name, key, records in sources:
        counts[f"records_{stage_name}"] += 0  # listed in the figures even when empty
        for rec in records:
            counts[f"records_{stage_name}"] += 1
            src = str(_get(rec, "source", "real"))
            if (src == "sim" and not config.include_sim) or (src == "real" and not config.include_real):
                counts[f"skipped_{src}_disabled"] += 1
            else:
                episodes += record_to_episodes(rec, stage_name, key, objects, config, sdf, fk, counts)
            done += 1
            report(0.5 * done / total, "records")
    return episodes


def _make_episode_ids_unique(episodes: Sequence[EpisodeData]) -> None:
    """Suffix repeated ``episode_id``s in place: the second ``x`` becomes ``x~1``, the third ``x~2``, …"""
    seen_ids: Counter = Counter()
    for ep in episodes:
        base = ep.row["episode_id"]
        if seen_ids[base]:
            ep.row["episode_id"] = f"{base}~{seen_ids[base]}"
        seen_ids[base] += 1


def _index_episodes(
    episodes: Sequence[EpisodeData], objects: ObjectTable, config: ShardsConfig
) -> tuple[SplitResult, list[str], int]:
    """Assign each episode its store index, split (``padhoi.dataset.splits.make_splits``), text id and start frame in
    place; returns the split result, the sorted texts and the total number of frames."""
    split_res = make_splits(
        [e.row["object_id"] for e in episodes],
        [e.row["source"] for e in episodes],
        dict(zip(objects.ids, objects.splits, strict=False)),
        config.split,
        [e.row.get("declared_split", "auto") for e in episodes],
    )
    split_of = split_res.split_of(len(episodes))
    texts = sorted({e.row["text"] for e in episodes})
    text_index = {t: i for i, t in enumerate(texts)}
    start = 0
    for i, ep in enumerate(episodes):
        ep.row.update(episode=i, split=split_of[i], text_id=text_index[ep.row["text"]], start_frame=start)
        start += ep.row["length"]
    return split_res, texts, start


def _write_tables(
    out: Path,
    episodes: Sequence[EpisodeData],
    objects: ObjectTable,
    texts: Sequence[str],
    splits: Mapping[str, Any],
) -> None:
    """Write the episode manifest (parquet, ``EPISODE_SCHEMA``), the objects, the texts and the splits files."""
    write_parquet(
        out / EPISODES_FILE,
        [{c: e.row.get(c) for c in EPISODE_COLUMNS} for e in episodes],
        schema=EPISODE_SCHEMA,
        metadata={"schema": HOI_SCHEMA, "schema_version": str(HOI_SCHEMA_VERSION)},
    )
    np.savez(
        out / OBJECTS_FILE,
        object_ids=np.asarray(objects.ids, dtype=str),
        families=np.asarray(objects.families, dtype=str),
        splits=np.asarray(objects.splits, dtype=str),
        bps=objects.bps,
        **({} if objects.bps_basis is None else {"bps_basis": objects.bps_basis}),
    )
    (out / TEXTS_FILE).write_text(json.dumps(texts, indent=1))
    (out / SPLITS_FILE).write_text(json.dumps(splits))


def _write_training_stats(
    out: Path, episodes: Sequence[EpisodeData], train: Sequence[int], config: ShardsConfig
) -> int:
    """Write the feature mean/std ``(220,)`` over the canonicalised windows of the ``train`` episodes
    (:func:`training_stats`); returns the number of frames counted."""

    def feats(i: int) -> np.ndarray:
        a = episodes[i].arrays
        return sequence_to_features(
            a["joints"], a["rot6d"], a["obj_trans"], a["obj_rot"], a["contacts"].astype(np.float32)
        )

    mean, std, n_stat = training_stats(
        feats, train, config.stats_window, config.stats_stride, config.std_floor
    )
    np.savez(out / STATS_FILE, mean=mean, std=std, n_frames=np.int64(n_stat))
    return n_stat


def _dataset_figures(
    episodes: Sequence[EpisodeData],
    frames: int,
    n_texts: int,
    n_stat: int,
    counts: Counter,
    split_figures: Mapping[str, Any],
) -> dict[str, Any]:
    """The dataset's figures: episode/frame counts by source and task, mean contact ratio, mean penetration (m),
    sim success rate, the record ``counts`` and the split figures."""
    rows = [e.row for e in episodes]
    pen = [r["penetration_m"] for r in rows if r["penetration_m"] is not None]
    succ = [r["success"] for r in rows if r["success"] is not None]
    figures: dict[str, Any] = {
        "episodes": len(rows),
        "frames": int(frames),
        "episodes_real": sum(r["source"] == "real" for r in rows),
        "episodes_sim": sum(r["source"] == "sim" for r in rows),
        "tasks": dict(Counter(r["task"] for r in rows)),
        "objects_used": len({r["object_id"] for r in rows}),
        "texts": n_texts,
        "stats_frames": n_stat,
        "mean_contact_ratio": float(np.mean([r["contact_ratio"] for r in rows])) if rows else 0.0,
        "mean_penetration_m": float(np.mean(pen)) if pen else None,
        "sim_success_rate": float(np.mean(succ)) if succ else None,
        **{k: int(v) for k, v in sorted(counts.items())},
        **split_figures,
    }
    if not math.isfinite(float(figures["mean_contact_ratio"])):
        figures["mean_contact_ratio"] = 0.0
    return figures
