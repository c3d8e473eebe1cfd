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
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from padhoi.dataset.configuration_dataset import ShardsConfig
from padhoi.dataset.episodes import (
    EpisodeData,
    ObjectTable,
    SdfFn,
    library_sdf,
    load_object_table,
    record_field,
    record_to_episodes,
)
from padhoi.dataset.features import (
    FEATURE_DIM_WITH_CONTACTS,
    canonicalize_window,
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
            src = str(record_field(rec, "source", "real"))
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
