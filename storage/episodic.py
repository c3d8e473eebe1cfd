"""Generic ragged episode store on Zarr v3, plus Parquet helpers for manifests.

Knows nothing of HOI: an episode store is a Zarr v3 group of per-frame arrays, all episodes'
frames concatenated along axis 0, plus an ``episode_ends`` index (exclusive frame ends, as in
diffusion_policy's ReplayBuffer / LeRobot).

Layout of a store at ``<url>``::

    zarr.json                 group; attrs["episodic"] = {format_version, schema, schema_version,
                              committed, n_frames, n_episodes, chunk_frames, shard_frames,
                              arrays: {name: {dtype, tail_shape, sha256: [per shard], nbytes: [per shard file]}},
                              episode_ends_sha256}; attrs["user"] = caller's attributes
    data/<name>/              (n_frames, *tail_shape) array, chunks (chunk_frames, *tail), sharding
                              codec with shards (shard_frames, *tail); one file per shard
    meta/episode_ends         (n_episodes,) int64

Writing: ``EpisodeStoreWriter.create`` fixes the episode lengths up front (so every array has its
final shape) and creates the store in a *staging* location; shard ``k`` covers frames
``[k * shard_frames, (k + 1) * shard_frames)`` of every array and is written by exactly one writer
(``write_shard``) — Zarr shards are read-modify-write objects, so two processes writing chunks of one
shard silently lose data. N workers may each ``EpisodeStoreWriter.attach(staging_url)`` and write
distinct shards; each write leaves a small receipt (checksums) in the staging store. ``commit`` then
writes ``episode_ends``, checksums and ``committed = true`` and (local paths) renames the staging
folder onto the final path, so a half-written store is never visible. Remote fsspec URLs
(``s3://…``) are written in place and become readable only when the commit flag lands last.

Reading: ``EpisodeStoreReader`` refuses uncommitted stores or a wrong schema, checks at open that
every array's shard files exist with their recorded sizes (Zarr would read a missing chunk as fill
values, i.e. zeros), wraps zarr/codec decode errors in ``StoreIntegrityError`` naming the store and
array, reads whole shards
(``read_array`` / ``read_shard``, an LRU block cache for ``read_frames``) and cuts windows in numpy;
``verify()`` checks counts, shapes, shard files, sizes and per-shard sha256 checksums.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import uuid
from collections import OrderedDict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zarr
from zarr.codecs import ZstdCodec

from storage.urls import filesystem, is_local, local_path

FORMAT_VERSION = 1
_ATTR = "episodic"
_RECEIPTS = "_receipts"


# --------------------------------------------------------------------------- errors
class EpisodeStoreError(RuntimeError):
    """Base class of episode-store errors."""


class IncompleteStoreError(EpisodeStoreError):
    """The store was never committed (interrupted write) or is not an episode store."""


class SchemaMismatchError(EpisodeStoreError):
    """The store's schema name/version differs from what the reader expects."""


class StoreIntegrityError(EpisodeStoreError):
    """The store's content disagrees with what was recorded at write time."""


class MissingShardError(StoreIntegrityError):
    """A shard file of an array is gone."""


class TruncatedArrayError(StoreIntegrityError):
    """An array has fewer frames than recorded, or a shard file is shorter than written."""


class ChecksumMismatchError(StoreIntegrityError):
    """A shard's content hash differs from the one recorded at write time."""


# --------------------------------------------------------------------------- url helpers
def _zarr_store(url: str | os.PathLike, read_only: bool, storage_options: dict | None = None):
    if is_local(url):
        return zarr.storage.LocalStore(local_path(url), read_only=read_only)
    return zarr.storage.FsspecStore.from_url(
        str(url), storage_options=storage_options or {}, read_only=read_only
    )


def _join(url: str, *parts: str) -> str:
    return "/".join([str(url).rstrip("/"), *parts])


def _sha256(block: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(block).tobytes()).hexdigest()


# --------------------------------------------------------------------------- specs
@dataclass(frozen=True)
class ArraySpec:
    """One per-frame array: its shape after the frame axis and its dtype (numpy name)."""

    tail_shape: tuple[int, ...]
    dtype: str = "float32"

    def __post_init__(self) -> None:
        object.__setattr__(self, "tail_shape", tuple(int(d) for d in self.tail_shape))
        np.dtype(self.dtype)  # raises on an unknown dtype name


@dataclass(frozen=True)
class ShardReceipt:
    """What one ``write_shard`` call wrote: per-array sha256 of the shard's frames."""

    index: int
    n_frames: int
    sha256: dict[str, str] = field(default_factory=dict)


def _shard_key(arr: zarr.Array, shard_index: int) -> str:
    return arr.metadata.encode_chunk_key((shard_index,) + (0,) * (arr.ndim - 1))


# --------------------------------------------------------------------------- writer
class EpisodeStoreWriter:
    """Creates an episode store in a staging location, writes whole shards, commits atomically.

    Typical serial use::

        w = EpisodeStoreWriter.create(url, {"pos": ArraySpec((3,))}, [len(e["pos"]) for e in eps],
                                      schema="my.schema", schema_version=1)
        w.write_episodes(eps)
        w.commit()

    Parallel use: give each worker ``w.staging_url`` and shard indices; it calls
    ``EpisodeStoreWriter.attach(staging_url).write_shard(k, blocks)`` with blocks of exactly
    ``shard_range(k)`` frames (``shard_pieces(k)`` says which episode frames those are); the
    coordinator calls ``w.commit()`` once all shards are written.
    """

    def __init__(self, staging_url: str, final_url: str, info: dict, storage_options: dict | None = None):
        self.staging_url = staging_url
        self.final_url = final_url
        self._info = info
        self._storage_options = storage_options
        self._group = zarr.open_group(_zarr_store(staging_url, False, storage_options), mode="r+")
        self.episode_ends = np.cumsum(np.asarray(info["episode_lengths"], dtype=np.int64))
        self._written: set[int] = set()

    # ---- creation / attachment
    @classmethod
    def create(
        cls,
        url: str | os.PathLike,
        specs: Mapping[str, ArraySpec],
        episode_lengths: Sequence[int],
        *,
        schema: str,
        schema_version: int,
        chunk_frames: int = 256,
        shard_frames: int = 4096,
        attrs: Mapping[str, Any] | None = None,
        overwrite: bool = False,
        compression_level: int = 3,
        storage_options: dict | None = None,
    ) -> EpisodeStoreWriter:
        """Create the staging store with every array at its final shape ``(sum(episode_lengths), *tail)``.

        ``chunk_frames`` frames per compressed chunk; ``shard_frames`` (a multiple of it) frames per
        shard file = the unit of one writer. ``attrs`` (JSON) are stored under ``attrs["user"]``.
        """
        url = str(url)
        if not specs:
            raise ValueError("EpisodeStoreWriter.create: specs is empty; give at least one per-frame array")
        for name in specs:
            if not name or "/" in name or name.startswith((".", "_")):
                raise ValueError(f"EpisodeStoreWriter.create: array name {name!r} must be a plain identifier")
        lengths = [int(n) for n in episode_lengths]
        if any(n <= 0 for n in lengths):
            bad = [i for i, n in enumerate(lengths) if n <= 0][:5]
            raise ValueError(
                f"EpisodeStoreWriter.create: episode_lengths must be > 0; episodes {bad} are empty"
            )
        if chunk_frames <= 0 or shard_frames <= 0 or shard_frames % chunk_frames:
            raise ValueError(
                f"EpisodeStoreWriter.create: shard_frames={shard_frames} must be a positive multiple "
                f"of chunk_frames={chunk_frames}"
            )
        fs, final_path = filesystem(url, storage_options)
        if fs.exists(final_path) and not overwrite:
            raise FileExistsError(f"episode store {url} already exists; pass overwrite=True to replace it")
        if is_local(url):
            p = local_path(url).absolute()
            p.parent.mkdir(parents=True, exist_ok=True)
            staging = str(p.parent / f".{p.name}.staging-{uuid.uuid4().hex[:8]}")
        else:
            if fs.exists(final_path):
                fs.rm(final_path, recursive=True)
            staging = url  # remote: in place; the commit flag makes it visible
        n_frames = int(sum(lengths))
        info = {
            "format_version": FORMAT_VERSION,
            "schema": str(schema),
            "schema_version": int(schema_version),
            "committed": False,
            "n_frames": n_frames,
            "n_episodes": len(lengths),
            "chunk_frames": int(chunk_frames),
            "shard_frames": int(shard_frames),
            "arrays": {
                k: {"dtype": np.dtype(s.dtype).name, "tail_shape": list(s.tail_shape)}
                for k, s in specs.items()
            },
            "episode_lengths": lengths,
            "final_url": url,
        }
        group = zarr.open_group(
            _zarr_store(staging, False, storage_options),
            mode="w",
            attributes={_ATTR: info, "user": dict(attrs or {})},
        )
        for name, spec in specs.items():
            group.create_array(
                f"data/{name}",
                shape=(n_frames, *spec.tail_shape),
                dtype=spec.dtype,
                chunks=(chunk_frames, *spec.tail_shape),
                shards=(shard_frames, *spec.tail_shape),
                compressors=ZstdCodec(level=compression_level),
                fill_value=0,
            )
        return cls(staging, url, info, storage_options)

    @classmethod
    def attach(cls, staging_url: str, storage_options: dict | None = None) -> EpisodeStoreWriter:
        """Open an existing (uncommitted) staging store in another process to write shards."""
        group = zarr.open_group(_zarr_store(staging_url, True, storage_options), mode="r")
        info = dict(group.attrs.get(_ATTR, {}))
        if not info or info.get("committed"):
            raise IncompleteStoreError(f"{staging_url} is not an uncommitted episode store staging area")
        return cls(staging_url, info["final_url"], info, storage_options)

    # ---- geometry
    @property
    def n_frames(self) -> int:
        return int(self._info["n_frames"])

    @property
    def shard_frames(self) -> int:
        return int(self._info["shard_frames"])

    @property
    def n_shards(self) -> int:
        return math.ceil(self.n_frames / self.shard_frames)

    @property
    def array_names(self) -> list[str]:
        return list(self._info["arrays"])

    def shard_range(self, index: int) -> tuple[int, int]:
        """Global frame range ``[start, stop)`` of shard ``index``."""
        if not 0 <= index < self.n_shards:
            raise IndexError(f"shard index {index} out of range [0, {self.n_shards})")
        start = index * self.shard_frames
        return start, min(start + self.shard_frames, self.n_frames)

    def shard_pieces(self, index: int) -> list[tuple[int, int, int]]:
        """``(episode, start_in_episode, stop_in_episode)`` pieces, in order, that make up shard ``index``."""
        return _pieces(self.episode_ends, *self.shard_range(index))

    # ---- writing
    def write_shard(self, index: int, blocks: Mapping[str, np.ndarray]) -> ShardReceipt:
        """Write frames ``shard_range(index)`` of every array (each block ``(stop - start, *tail)``)."""
        start, stop = self.shard_range(index)
        missing = set(self.array_names) - set(blocks)
        extra = set(blocks) - set(self.array_names)
        if missing or extra:
            raise ValueError(
                f"write_shard({index}): arrays missing {sorted(missing)}, unknown {sorted(extra)}"
            )
        sums = {}
        for name in self.array_names:
            spec = self._info["arrays"][name]
            block = np.asarray(blocks[name])
            want = (stop - start, *spec["tail_shape"])
            if block.shape != tuple(want):
                raise ValueError(
                    f"write_shard({index}): array {name!r} block has shape {block.shape}; expected {want}"
                )
            block = np.ascontiguousarray(block, dtype=spec["dtype"])
            # all-fill-value chunks must still be written: every shard file exists and is checksummed
            with zarr.config.set({"array.write_empty_chunks": True}):
                self._group[f"data/{name}"][start:stop] = block
            sums[name] = _sha256(block)
        receipt = ShardReceipt(index=index, n_frames=stop - start, sha256=sums)
        fs, root = filesystem(self.staging_url, self._storage_options)
        fs.makedirs(_join(root, _RECEIPTS), exist_ok=True)
        with fs.open(_join(root, _RECEIPTS, f"{index}.json"), "w") as fh:
            json.dump({"index": index, "n_frames": stop - start, "sha256": sums}, fh)
        self._written.add(index)
        return receipt

    def write_episodes(
        self, episodes: Iterable[Mapping[str, np.ndarray]], progress: bool = False
    ) -> list[ShardReceipt]:
        """Serial convenience: stream episodes (in order, lengths as declared) into whole shards."""
        from tqdm import tqdm

        lengths = self._info["episode_lengths"]
        receipts: list[ShardReceipt] = []
        buf: dict[str, list[np.ndarray]] = {n: [] for n in self.array_names}
        buffered, shard, count = 0, 0, 0
        for i, ep in enumerate(tqdm(episodes, total=len(lengths), disable=not progress, desc="episodes")):
            if i >= len(lengths):
                raise ValueError(f"write_episodes: got more than the {len(lengths)} declared episodes")
            n = len(ep[self.array_names[0]])
            if n != lengths[i]:
                raise ValueError(f"write_episodes: episode {i} has {n} frames; {lengths[i]} were declared")
            for name in self.array_names:
                if name not in ep:
                    raise ValueError(f"write_episodes: episode {i} lacks array {name!r}")
                buf[name].append(np.asarray(ep[name]))
            buffered += n
            count += 1
            while (
                shard < self.n_shards and buffered >= self.shard_range(shard)[1] - self.shard_range(shard)[0]
            ):
                size = self.shard_range(shard)[1] - self.shard_range(shard)[0]
                cat = {name: np.concatenate(buf[name], 0) for name in self.array_names}
                receipts.append(self.write_shard(shard, {k: v[:size] for k, v in cat.items()}))
                buf = {k: [v[size:]] for k, v in cat.items()}
                buffered -= size
                shard += 1
        if count != len(lengths):
            raise ValueError(f"write_episodes: got {count} episodes; {len(lengths)} were declared")
        return receipts

    def commit(self) -> str:
        """Check every shard was written, record checksums/sizes, mark committed, make it visible.

        Returns the final URL.
        """
        fs, root = filesystem(self.staging_url, self._storage_options)
        receipts: dict[int, dict] = {}
        rdir = _join(root, _RECEIPTS)
        if fs.exists(rdir):
            for p in fs.ls(rdir, detail=False):
                with fs.open(p, "r") as fh:
                    r = json.load(fh)
                receipts[int(r["index"])] = r
        missing = [k for k in range(self.n_shards) if k not in receipts]
        if missing:
            raise IncompleteStoreError(
                f"commit: shards {missing[:10]} of {self.n_shards} were never written; "
                f"write them (write_shard) before committing {self.final_url}"
            )
        info = dict(self._info)
        arrays = {}
        for name, spec in info["arrays"].items():
            arr = self._group[f"data/{name}"]
            sizes = [
                int(fs.size(_join(root, "data", name, _shard_key(arr, k)))) for k in range(self.n_shards)
            ]
            arrays[name] = {
                **spec,
                "sha256": [receipts[k]["sha256"][name] for k in range(self.n_shards)],
                "nbytes": sizes,
            }
        ends = self.episode_ends
        self._group.create_array(
            "meta/episode_ends", shape=ends.shape, dtype="int64", chunks=(max(len(ends), 1),), fill_value=0
        )
        if len(ends):
            self._group["meta/episode_ends"][:] = ends
        info.update(arrays=arrays, episode_ends_sha256=_sha256(ends), committed=True)
        info.pop("final_url", None)
        info.pop("episode_lengths", None)
        fs.rm(rdir, recursive=True) if fs.exists(rdir) else None
        self._group.attrs.update({_ATTR: info})  # the commit flag lands last
        if is_local(self.final_url) and self.staging_url != self.final_url:
            final = local_path(self.final_url).absolute()
            old = None
            if final.exists():
                old = final.parent / f".{final.name}.old-{uuid.uuid4().hex[:8]}"
                os.rename(final, old)
            os.rename(self.staging_url, final)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        return self.final_url

    def abort(self) -> None:
        """Delete the staging store (nothing becomes visible)."""
        fs, root = filesystem(self.staging_url, self._storage_options)
        if fs.exists(root):
            fs.rm(root, recursive=True)


def _pieces(episode_ends: np.ndarray, start: int, stop: int) -> list[tuple[int, int, int]]:
    starts = np.concatenate([[0], episode_ends[:-1]]) if len(episode_ends) else np.zeros(0, np.int64)
    first = int(np.searchsorted(episode_ends, start, side="right"))
    out = []
    e = first
    while e < len(episode_ends) and starts[e] < stop:
        s0 = max(start, int(starts[e]))
        s1 = min(stop, int(episode_ends[e]))
        out.append((e, s0 - int(starts[e]), s1 - int(starts[e])))
        e += 1
    return out


# --------------------------------------------------------------------------- reader
@dataclass
class VerifyReport:
    """Outcome of ``EpisodeStoreReader.verify`` (raised errors carry the details instead)."""

    n_frames: int
    n_episodes: int
    n_shards: int
    arrays: list[str]
    checked_checksums: bool


class EpisodeStoreReader:
    """Read-only view of a committed episode store.

    ``schema`` / ``schema_version``: when given, a store written with another schema raises
    ``SchemaMismatchError``. ``cache_bytes``: memory budget of the decoded shard blocks
    ``read_frames`` keeps (LRU; at least one block is always kept).
    """

    def __init__(
        self,
        url: str | os.PathLike,
        *,
        schema: str | None = None,
        schema_version: int | None = None,
        storage_options: dict | None = None,
        cache_bytes: int = 512 * 2**20,
    ):
        self.url = str(url)
        self._storage_options = storage_options
        fs, root = filesystem(self.url, storage_options)
        if not fs.exists(_join(root, "zarr.json")):
            raise IncompleteStoreError(
                f"{self.url}: no episode store here (zarr.json missing); an interrupted "
                "write leaves only a hidden '.<name>.staging-*' folder — rebuild the store"
            )
        self._group = zarr.open_group(_zarr_store(self.url, True, storage_options), mode="r")
        info = self._group.attrs.get(_ATTR)
        if not info:
            raise IncompleteStoreError(
                f"{self.url}: a Zarr group but not an episode store (attrs['{_ATTR}'] missing)"
            )
        if not info.get("committed"):
            raise IncompleteStoreError(
                f"{self.url}: the store was never committed (interrupted write); rebuild it"
            )
        if info.get("format_version") != FORMAT_VERSION:
            raise SchemaMismatchError(
                f"{self.url}: episodic format_version {info.get('format_version')}, this code "
                f"reads {FORMAT_VERSION}; rebuild the store with this version"
            )
        if schema is not None and info["schema"] != schema:
            raise SchemaMismatchError(f"{self.url}: schema {info['schema']!r}, expected {schema!r}")
        if schema_version is not None and int(info["schema_version"]) != int(schema_version):
            raise SchemaMismatchError(
                f"{self.url}: schema {info['schema']!r} version {info['schema_version']}, "
                f"this code expects version {schema_version}; rebuild the store"
            )
        self.info = info
        self.attrs: dict[str, Any] = dict(self._group.attrs.get("user", {}))
        self.episode_ends = self._read_episode_ends()
        self.episode_starts = (
            np.concatenate([[0], self.episode_ends[:-1]]).astype(np.int64)
            if len(self.episode_ends)
            else np.zeros(0, np.int64)
        )
        self._cache: OrderedDict[tuple[str, int], np.ndarray] = OrderedDict()
        self._cache_bytes = int(cache_bytes)
        self._cached = 0
        self._check_shard_files()

    def _read_episode_ends(self) -> np.ndarray:
        """``meta/episode_ends``; a missing chunk (zarr would give zeros) or a decode error raises."""
        try:
            arr = self._group["meta/episode_ends"]
        except KeyError:
            raise MissingShardError(f"{self.url}: meta/episode_ends is gone; rebuild the store") from None
        if int(self.info.get("n_episodes", 0)) > 0:
            fs, root = filesystem(self.url, self._storage_options)
            path = _join(root, "meta", "episode_ends", arr.metadata.encode_chunk_key((0,)))
            if not fs.exists(path):
                raise MissingShardError(
                    f"{self.url}: meta/episode_ends chunk is missing: {path}; rebuild the store"
                )
        try:
            return np.asarray(arr[:], dtype=np.int64)
        except Exception as exc:  # zarr / codec errors
            raise StoreIntegrityError(
                f"{self.url}: meta/episode_ends fails to decode ({type(exc).__name__}: {exc}); rebuild the store"
            ) from exc

    def _check_shard_files(self) -> None:
        """Every array's shard files exist with the sizes recorded at commit (one listing per array).

        Zarr returns fill values for a missing chunk; without this a deleted shard reads as zeros."""
        fs, root = filesystem(self.url, self._storage_options)
        for name in self.array_names:
            a = self._array_info(name)
            try:
                arr = self._group[f"data/{name}"]
            except KeyError:
                raise MissingShardError(
                    f"{self.url}: array {name!r} is gone (data/{name}); rebuild the store"
                ) from None
            base = _join(root, "data", name)
            try:
                listing = fs.find(base, detail=True)
            except FileNotFoundError:
                listing = {}
            sizes = {str(k).rstrip("/"): v.get("size") for k, v in listing.items()}
            nbytes = a.get("nbytes") or []
            for k in range(self.n_shards):
                path = _join(base, _shard_key(arr, k))
                if path not in sizes:
                    raise MissingShardError(
                        f"{self.url}: array {name!r} shard {k} (frames {k * self.shard_frames}..) is "
                        f"missing: {path}; rebuild the store"
                    )
                if k < len(nbytes) and sizes[path] is not None and int(sizes[path]) != int(nbytes[k]):
                    raise TruncatedArrayError(
                        f"{self.url}: array {name!r} shard {k} file is {sizes[path]} bytes; "
                        f"{nbytes[k]} were written: {path}; rebuild the store"
                    )

    def _read(self, name: str, start: int, stop: int | None) -> np.ndarray:
        """Frames ``[start, stop)`` of ``name`` through zarr; decode errors name the store and array."""
        try:
            return np.asarray(self._group[f"data/{name}"][start:stop])
        except EpisodeStoreError:
            raise
        except Exception as exc:  # zarr / codec errors (checksum, truncated zstd frame, missing key)
            raise StoreIntegrityError(
                f"{self.url}: array {name!r} frames [{start}, {stop if stop is not None else self.n_frames}) "
                f"fail to decode ({type(exc).__name__}: {exc}); the store is corrupt: rebuild it"
            ) from exc

    # ---- shape of the store
    @property
    def schema(self) -> str:
        return str(self.info["schema"])

    @property
    def schema_version(self) -> int:
        return int(self.info["schema_version"])

    @property
    def n_frames(self) -> int:
        return int(self.info["n_frames"])

    @property
    def n_episodes(self) -> int:
        return int(self.info["n_episodes"])

    @property
    def shard_frames(self) -> int:
        return int(self.info["shard_frames"])

    @property
    def n_shards(self) -> int:
        return math.ceil(self.n_frames / self.shard_frames)

    @property
    def array_names(self) -> list[str]:
        return list(self.info["arrays"])

    @property
    def episode_lengths(self) -> np.ndarray:
        return self.episode_ends - self.episode_starts

    def spec(self, name: str) -> ArraySpec:
        a = self._array_info(name)
        return ArraySpec(tuple(a["tail_shape"]), a["dtype"])

    def episode_range(self, episode: int) -> tuple[int, int]:
        if not 0 <= episode < self.n_episodes:
            raise IndexError(f"episode {episode} out of range [0, {self.n_episodes})")
        return int(self.episode_starts[episode]), int(self.episode_ends[episode])

    def _array_info(self, name: str) -> dict:
        if name not in self.info["arrays"]:
            raise KeyError(f"{self.url}: no array {name!r}; arrays are {self.array_names}")
        return self.info["arrays"][name]

    # ---- reading (whole blocks)
    def read_array(self, name: str) -> np.ndarray:
        """The whole ``(n_frames, *tail)`` array (reads every shard once)."""
        self._array_info(name)
        return self._read(name, 0, None)

    def load(self, names: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """Whole arrays for ``names`` (default: all)."""
        return {n: self.read_array(n) for n in (names or self.array_names)}

    def read_shard(self, name: str, index: int) -> np.ndarray:
        """Frames of shard ``index`` of array ``name`` (one shard file, decoded)."""
        self._array_info(name)
        if not 0 <= index < self.n_shards:
            raise IndexError(f"shard {index} out of range [0, {self.n_shards})")
        s = index * self.shard_frames
        return self._read(name, s, min(s + self.shard_frames, self.n_frames))

    def read_frames(self, name: str, start: int, stop: int) -> np.ndarray:
        """Frames ``[start, stop)`` of ``name``, assembled from cached whole shard blocks."""
        if not 0 <= start <= stop <= self.n_frames:
            raise IndexError(f"frames [{start}, {stop}) out of range [0, {self.n_frames}]")
        if start == stop:
            spec = self.spec(name)
            return np.zeros((0, *spec.tail_shape), spec.dtype)
        out = []
        for k in range(start // self.shard_frames, (stop - 1) // self.shard_frames + 1):
            key = (name, k)
            if key in self._cache:
                self._cache.move_to_end(key)
            else:
                self._cache[key] = self.read_shard(name, k)
                self._cached += self._cache[key].nbytes
                while self._cached > self._cache_bytes and len(self._cache) > 1:
                    self._cached -= self._cache.popitem(last=False)[1].nbytes
            base = k * self.shard_frames
            blk = self._cache[key]
            out.append(blk[max(start - base, 0) : min(stop - base, len(blk))])
        return out[0] if len(out) == 1 else np.concatenate(out, 0)

    def read_episode(self, episode: int, names: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        s, e = self.episode_range(episode)
        return {n: self.read_frames(n, s, e) for n in (names or self.array_names)}

    # ---- integrity
    def verify(self, checksums: bool = True) -> VerifyReport:
        """Check counts, array shapes, shard files (existence, byte size) and, with ``checksums``,
        each shard's sha256 against what was recorded at write time. Raises a ``StoreIntegrityError``
        subclass naming the array and shard on the first problem."""
        fs, root = filesystem(self.url, self._storage_options)
        ends = self.episode_ends
        if len(ends) != self.n_episodes or (len(ends) and int(ends[-1]) != self.n_frames):
            raise TruncatedArrayError(
                f"{self.url}: episode_ends has {len(ends)} entries ending at "
                f"{int(ends[-1]) if len(ends) else 0}; recorded {self.n_episodes} episodes, "
                f"{self.n_frames} frames"
            )
        if len(ends) and (np.any(np.diff(ends) <= 0) or ends[0] <= 0):
            raise StoreIntegrityError(f"{self.url}: episode_ends is not strictly increasing")
        if _sha256(ends) != self.info.get("episode_ends_sha256"):
            raise ChecksumMismatchError(
                f"{self.url}: episode_ends checksum differs from the one recorded at commit"
            )
        for name in self.array_names:
            a = self._array_info(name)
            try:
                arr = self._group[f"data/{name}"]
            except KeyError as exc:
                raise MissingShardError(
                    f"{self.url}: array {name!r} is gone (data/{name}); rebuild the store"
                ) from exc
            want = (self.n_frames, *a["tail_shape"])
            if tuple(arr.shape) != tuple(want):
                raise TruncatedArrayError(
                    f"{self.url}: array {name!r} has shape {tuple(arr.shape)}; recorded {want}"
                )
            if str(arr.dtype) != a["dtype"]:
                raise SchemaMismatchError(
                    f"{self.url}: array {name!r} has dtype {arr.dtype}; recorded {a['dtype']}"
                )
            if len(a.get("sha256", [])) != self.n_shards:
                raise StoreIntegrityError(
                    f"{self.url}: array {name!r} records {len(a.get('sha256', []))} shard "
                    f"checksums for {self.n_shards} shards"
                )
            for k in range(self.n_shards):
                path = _join(root, "data", name, _shard_key(arr, k))
                if not fs.exists(path):
                    raise MissingShardError(
                        f"{self.url}: array {name!r} shard {k} (frames "
                        f"{k * self.shard_frames}..) is missing: {path}; rebuild the store"
                    )
                size = int(fs.size(path))
                if size != int(a["nbytes"][k]):
                    raise TruncatedArrayError(
                        f"{self.url}: array {name!r} shard {k} file is {size} bytes; "
                        f"{a['nbytes'][k]} were written: {path}"
                    )
                if checksums:
                    try:
                        block = self.read_shard(name, k)
                    except Exception as exc:  # a corrupt shard fails to decode
                        raise StoreIntegrityError(
                            f"{self.url}: array {name!r} shard {k} fails to decode: {exc}"
                        ) from exc
                    if _sha256(np.ascontiguousarray(block, dtype=a["dtype"])) != a["sha256"][k]:
                        raise ChecksumMismatchError(
                            f"{self.url}: array {name!r} shard {k} content differs from "
                            "the checksum recorded at write time"
                        )
        return VerifyReport(self.n_frames, self.n_episodes, self.n_shards, self.array_names, checksums)


__all__ = [
    "FORMAT_VERSION",
    "ArraySpec",
    "ShardReceipt",
    "EpisodeStoreWriter",
    "EpisodeStoreReader",
    "VerifyReport",
    "EpisodeStoreError",
    "IncompleteStoreError",
    "SchemaMismatchError",
    "StoreIntegrityError",
    "MissingShardError",
    "TruncatedArrayError",
    "ChecksumMismatchError",
]
