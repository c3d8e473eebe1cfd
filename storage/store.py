"""Content-addressed artifact store.

Layout: ``<root>/<stage>/<key>/manifest.json`` plus the artifact's files. The manifest records
each file's size and sha256, the config and upstream keys that made it, and the stage's figures.

Publishing is atomic. On a local root the artifact is written into ``<root>/.staging/<uuid>/``
and renamed into place, so a half-written artifact is never visible. On a remote fsspec root
(``s3://…``) files are uploaded first and ``manifest.json`` last: an artifact exists only once
its manifest does. Reads verify sizes and hashes against the manifest.

Trust boundaries:

- **Marker.** A store is a root holding ``.padhoi-store.json`` (format name and version), written
  when the store is created. Writes (staging, publish, run records, leases), ``gc`` and the
  store-wide ``verify_all`` refuse any other root (``NotAStoreError``): a missing or empty folder
  becomes a store on the first write; a markerless folder with only the store's own layout (stage
  folders of key folders, ``.staging/``, ``runs/``, and at least one manifest, run record or
  staging folder: a store from before the marker) is adopted (the marker is written); anything
  else (a project folder, ``store.root=`` empty) is refused and left untouched.
- **Leases.** A run in progress holds ``runs/<run_id>.inprogress`` (pid, host, start time, the
  artifacts and staging folders it uses; ``RunLease``), removed when it ends. A lease is stale when
  its pid is dead on this host. ``gc`` never removes what a live lease names (and its upstream),
  nor anything (artifact or staging folder) newer than the oldest live lease's start.
- **Key locks.** Compute-and-publish of one ``(stage, key)`` holds ``runs/<stage>-<key>.lock`` (``key_lock``, an
  exclusive ``flock``): a second run that wants the same key waits, re-checks, and reuses what the first published.
  Local roots only: on a remote fsspec root (``s3://…``) there is no cross-machine lock (two machines may compute the
  same key; the last publish wins, both copies being the same recipe). Publish never replaces a valid artifact
  (a concurrent reader keeps its files); only a missing or corrupt one.
- **Corruption.** A key folder whose manifest is missing, not JSON or not of the manifest schema is
  corrupt: ``verify``/``verify_all`` report it, ``entries`` lists it with its problem, ``gc``
  treats it as unreachable garbage, and the runner recomputes it (``is_valid`` is False).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
import socket
import tempfile
import threading
import time
import uuid
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import fsspec
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from storage.hashing import canonical_json, sha256_file

MANIFEST = "manifest.json"
STAGING = ".staging"
RUNS = "runs"
MARKER = ".padhoi-store.json"
STORE_FORMAT = "padhoi-artifact-store"
STORE_FORMAT_VERSION = 1
LEASE_SUFFIX = ".inprogress"
LOCK_SUFFIX = ".lock"
# gc keeps anything modified later than (oldest live lease start - LEASE_SLACK_S): clock skew of shared disks.
LEASE_SLACK_S = 300.0
# A run rewrites its lease every LEASE_HEARTBEAT_S; a lease not rewritten for LEASE_EXPIRY_S is stale on any host
# (its machine died, or lost the store), so gc may reclaim what only it protected.
LEASE_HEARTBEAT_S = 60.0
LEASE_EXPIRY_S = 900.0


class ArtifactNotFoundError(FileNotFoundError):
    """The requested artifact has no published manifest."""


class ArtifactCorruptError(RuntimeError):
    """An artifact's files disagree with its manifest (or the manifest is unreadable)."""


class NotAStoreError(ValueError):
    """The root is not an artifact store (no marker and not the store's own layout)."""


class ArtifactRef(BaseModel):
    """Small, frozen pointer to a published artifact (what flow tasks return)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    stage: str
    key: str
    root: str

    @property
    def short(self) -> str:
        return f"{self.stage}/{self.key[:12]}"


class FileEntry(BaseModel):
    model_config = ConfigDict(extra="forbid")
    size: int
    sha256: str


class Manifest(BaseModel):
    """What ``manifest.json`` holds."""

    model_config = ConfigDict(extra="forbid")

    key: str
    stage: str
    schema_version: int
    config: dict[str, Any]
    upstream: dict[str, str] = Field(default_factory=dict)  # upstream stage -> key
    code_version: str
    created: str
    duration_s: float = 0.0
    files: dict[str, FileEntry] = Field(default_factory=dict)
    figures: dict[str, Any] = Field(default_factory=dict)


@dataclass(frozen=True)
class ArtifactEntry:
    """One key folder of the store: its manifest, or why it could not be read (corrupt)."""

    stage: str
    key: str
    manifest: Manifest | None
    problem: str | None = None  # None = the manifest is readable

    @property
    def short(self) -> str:
        return f"{self.stage}/{self.key[:12]}"


def _now() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat()


def _iso_to_ts(text: Any) -> float | None:
    try:
        return _dt.datetime.fromisoformat(str(text)).timestamp()
    except (TypeError, ValueError):
        return None


def _validation_summary(exc: ValidationError, limit: int = 3) -> str:
    """``field: message; ...`` of a pydantic error, on one line."""
    errs = exc.errors()
    parts = [f"{'.'.join(str(p) for p in e['loc']) or '<root>'}: {e['msg']}" for e in errs[:limit]]
    more = f" (+{len(errs) - limit} more)" if len(errs) > limit else ""
    return "; ".join(parts) + more


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    except (OverflowError, ValueError):
        return False
    return True


class RunLease:
    """A run's in-progress registration, ``<root>/runs/<run_id>.inprogress`` (JSON).

    Holds pid, host, start time and the artifacts (``stage/key``) and staging folders the run
    uses; ``gc`` leaves all of them (and anything newer than the start) alone until ``release``.
    Use as a context manager, or call ``release`` in a ``finally``.
    """

    def __init__(self, store: ArtifactStore, run_id: str, info: dict[str, Any] | None = None) -> None:
        if not run_id or "/" in run_id or run_id.startswith("."):
            raise ValueError(f"run id {run_id!r} must be a plain file name (no '/', not hidden)")
        self.store = store
        self.run_id = run_id
        self.path = store._join(RUNS, run_id + LEASE_SUFFIX)
        self.data: dict[str, Any] = {
            "run_id": run_id,
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": _now(),
            "started_ts": time.time(),
            "artifacts": [],
            "staging": [],
            "info": dict(info or {}),
            "heartbeat_ts": time.time(),
        }
        self.released = False
        self._lock = threading.Lock()  # one writer at a time: the run's thread, the heartbeat
        self._stop = threading.Event()
        self._write()
        self._beat = threading.Thread(target=self._heartbeat, name=f"lease-{run_id}", daemon=True)
        self._beat.start()

    def _write(self) -> None:
        with self._lock:
            if not self.released:
                self.store._write_json(self.path, self.data)

    def _heartbeat(self) -> None:
        """Rewrite the lease every ``LEASE_HEARTBEAT_S`` until released (a failed write is retried next beat)."""
        while not self._stop.wait(LEASE_HEARTBEAT_S):
            self.data["heartbeat_ts"] = time.time()
            try:
                self._write()
            except OSError:
                continue

    def add(self, artifacts: Iterable[tuple[str, str]] = (), staging: Iterable[str | Path] = ()) -> None:
        """Register ``(stage, key)`` pairs and staging folders this run uses (before it uses them)."""
        if self.released:
            return
        arts = {tuple(a) for a in self.data["artifacts"]}
        stg = set(self.data["staging"])
        new_arts = [[s, k] for s, k in artifacts if (s, k) not in arts]
        new_stg = [Path(p).name for p in staging if Path(p).name not in stg]
        if new_arts or new_stg:
            self.data["artifacts"].extend(new_arts)
            self.data["staging"].extend(new_stg)
            self._write()

    def release(self) -> None:
        """Remove the lease (the run is over)."""
        with self._lock:
            if self.released:
                return
            self.released = True
        self._stop.set()
        if self._beat is not threading.current_thread():
            self._beat.join(timeout=5.0)
        try:
            self.store.fs.rm(self.path)
        except FileNotFoundError:
            pass

    def __enter__(self) -> RunLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


class ArtifactStore:
    """Content-addressed store on a local folder or any fsspec URL."""

    def __init__(self, root: str | Path, cache_dir: str | Path | None = None) -> None:
        root = str(root)
        if not root.strip():
            raise NotAStoreError(
                "store root is empty; set store.root to a folder of its own "
                "(e.g. --set store.root=.padhoi/artifacts)"
            )
        # no listings cache: other processes and machines write the same root, and a cached listing would hide
        # their manifests, leases and marker (s3fs answers exists/info from it too)
        try:
            self.fs, path = fsspec.core.url_to_fs(root, use_listings_cache=False)
        except TypeError:  # a filesystem that takes no such option (sftp passes its options on to ssh)
            self.fs, path = fsspec.core.url_to_fs(root)
        self.is_local = "file" in (
            self.fs.protocol if isinstance(self.fs.protocol, tuple) else (self.fs.protocol,)
        )
        if self.is_local:
            path = str(Path(path).resolve())
        self.root = path.rstrip("/") or "/"
        self.url = root if not self.is_local else self.root
        self.cache_dir = Path(cache_dir) if cache_dir else Path(tempfile.gettempdir()) / "artifact-cache"
        self._checked = False

    # ------------------------------------------------------------------ paths
    def _join(self, *parts: str) -> str:
        return "/".join([self.root.rstrip("/"), *parts])

    def artifact_path(self, stage: str, key: str) -> str:
        return self._join(stage, key)

    def ref(self, stage: str, key: str) -> ArtifactRef:
        return ArtifactRef(stage=stage, key=key, root=self.url)

    def _ls(self, path: str) -> list[dict[str, Any]]:
        """Entries of a folder (name, type, mtime, ...); [] when it does not exist."""
        try:
            entries = self.fs.ls(path, detail=True)
        except (FileNotFoundError, NotADirectoryError):
            return []
        out = []
        for e in entries:
            name = Path(str(e["name"]).rstrip("/")).name
            if name and str(e["name"]).rstrip("/") != path.rstrip("/"):
                out.append({**e, "base": name})
        return out

    def _mtime(self, entry: dict[str, Any]) -> float | None:
        for k in ("mtime", "LastModified", "last_modified", "created"):
            v = entry.get(k)
            if isinstance(v, (int, float)):
                return float(v)
            if isinstance(v, _dt.datetime):
                return v.timestamp()
        return None

    def _write_json(self, path: str, data: dict[str, Any]) -> None:
        text = json.dumps(data, indent=2, sort_keys=True)
        self.fs.makedirs(str(Path(path).parent) if self.is_local else path.rsplit("/", 1)[0], exist_ok=True)
        if self.is_local:  # atomic: readers never see half a file
            tmp = f"{path}.tmp-{uuid.uuid4().hex[:8]}"
            Path(tmp).write_text(text)
            os.replace(tmp, path)
        else:
            with self.fs.open(path, "w") as f:
                f.write(text)

    # ------------------------------------------------------------------ the store marker
    def _layout_problem(self, entries: list[dict[str, Any]]) -> str | None:
        """Why a markerless, non-empty root is not a store of the known layout (None = it is one)."""
        evidence = False
        for e in sorted(entries, key=lambda e: (e.get("type") == "directory", e["base"])):  # files first
            name = e["base"]
            if e.get("type") != "directory" and name.startswith(f"{MARKER}.tmp"):
                continue  # a marker another run is writing
            if e.get("type") != "directory":
                return f"it holds the file {name!r}"
            if name == STAGING:
                evidence = True
                continue
            if name == RUNS:
                for r in self._ls(self._join(RUNS)):
                    if r.get("type") == "directory" or not r["base"].endswith(
                        (".json", LEASE_SUFFIX, LOCK_SUFFIX)
                    ):
                        return f"{RUNS}/{r['base']} is not a run record"
                    evidence = True
                continue
            if name.startswith("."):
                return f"it holds the hidden folder {name!r}"
            for k in self._ls(self._join(name)):
                if k.get("type") != "directory":
                    return f"{name}/{k['base']} is a file, not an artifact folder"
                if not evidence and self.fs.exists(self._join(name, k["base"], MANIFEST)):
                    evidence = True
        return None if evidence else "no manifest, run record or staging folder in it"

    def ensure_store(self, create: bool = False, allow_empty: bool = False) -> None:
        """Check the root is an artifact store (module docs: marker, adoption); raise ``NotAStoreError``.

        ``create``: a missing or empty root becomes a store (the marker is written);
        ``allow_empty``: a missing or empty root passes without becoming one (read-only listings).
        """
        if self._checked:
            return
        marker = self._join(MARKER)
        if not self.fs.exists(marker) and create and self._marker_in_flight():
            # another run is creating this store right now (its marker is being written): wait for it
            for _ in range(100):
                time.sleep(0.02)
                if self.fs.exists(marker):
                    break
        if self.fs.exists(marker):
            try:
                info = self._read_marker(marker)
                fmt, version = info.get("format"), int(info.get("version", 0))
            except (OSError, ValueError, TypeError, AttributeError) as exc:
                raise NotAStoreError(
                    f"{self.url}/{MARKER} is unreadable ({exc}); restore it or point store.root elsewhere"
                ) from None
            if fmt != STORE_FORMAT or version > STORE_FORMAT_VERSION:
                raise NotAStoreError(
                    f"{self.url}/{MARKER}: format {fmt!r} version {version}; this code reads "
                    f"{STORE_FORMAT!r} up to version {STORE_FORMAT_VERSION}: upgrade padhoi or use another root"
                )
            self._checked = True
            return
        if self.fs.exists(self.root) and not self.fs.isdir(self.root):
            raise NotAStoreError(f"store root {self.url} is a file; set store.root to a folder of its own")
        entries = [e for e in self._ls(self.root) if not e["base"].startswith(f"{MARKER}.tmp")]
        if any(e["base"] == MARKER for e in entries):  # another run wrote the marker since we looked: read it
            return self.ensure_store(create, allow_empty)
        if not entries:
            if allow_empty and not create:
                return
            if not create:
                raise NotAStoreError(
                    f"{self.url} is not an artifact store (empty or missing, no {MARKER}); "
                    "run a pipeline into it first or fix store.root"
                )
            self._write_marker(adopted=False)
            return
        problem = self._layout_problem(entries)
        if problem is not None:
            raise NotAStoreError(
                f"{self.url} is not an artifact store (no {MARKER}; {problem}); refusing to touch it: "
                "set store.root to a folder of its own (e.g. --set store.root=.padhoi/artifacts)"
            )
        self._write_marker(adopted=True)  # a store from before the marker: adopt it

    def _read_marker(self, marker: str, tries: int = 5) -> Any:
        """The marker's JSON. On a remote root, runs creating a fresh store at once each upload the marker;
        a read that overlaps a rewrite fails (s3fs: the object changed under it) and is retried."""
        for attempt in range(tries - 1):
            try:
                with self.fs.open(marker, "r") as f:
                    return json.load(f)
            except FileNotFoundError:
                raise
            except OSError:
                time.sleep(0.1 * (attempt + 1))
        with self.fs.open(marker, "r") as f:
            return json.load(f)

    def _marker_in_flight(self) -> bool:
        """A marker being written by another run (its temporary file next to where the marker goes)."""
        return any(e["base"].startswith(f"{MARKER}.tmp") for e in self._ls(self.root))

    def _write_marker(self, adopted: bool) -> None:
        if self.is_local:
            Path(self.root).mkdir(parents=True, exist_ok=True)
        info = {"format": STORE_FORMAT, "version": STORE_FORMAT_VERSION, "created": _now()}
        if adopted:
            info["adopted"] = True
        try:
            self._write_json(self._join(MARKER), info)
        except OSError:  # a read-only store can still be checked; writes will fail on their own
            pass
        self._checked = True

    # ------------------------------------------------------------------ queries
    def exists(self, stage: str, key: str) -> bool:
        """True when a manifest is published (files not re-hashed; use ``verify`` for that)."""
        return self.fs.exists(self._join(stage, key, MANIFEST))

    def manifest(self, stage: str, key: str) -> Manifest:
        """The artifact's manifest; ``ArtifactNotFoundError`` or ``ArtifactCorruptError`` (one line)."""
        path = self._join(stage, key, MANIFEST)
        try:
            with self.fs.open(path, "r") as f:
                data = json.load(f)
        except FileNotFoundError as exc:
            raise ArtifactNotFoundError(f"no artifact {stage}/{key} under {self.url}") from exc
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ArtifactCorruptError(
                f"{path}: manifest is not valid JSON ({exc}); rerun the stage to recompute it"
            ) from None
        try:
            return Manifest.model_validate(data)
        except ValidationError as exc:
            raise ArtifactCorruptError(
                f"{path}: manifest does not match the manifest schema ({_validation_summary(exc)}); "
                "rerun the stage to recompute it"
            ) from None

    def verify(self, stage: str, key: str, deep: bool = True) -> list[str]:
        """Problems found (empty = healthy): missing/unreadable manifest, missing/extra files, size or
        sha256 mismatches."""
        try:
            man = self.manifest(stage, key)
        except ArtifactNotFoundError:
            if self.fs.exists(self._join(stage, key)):
                return [f"{stage}/{key}: {MANIFEST} is missing (deleted or an interrupted upload)"]
            return [f"no artifact {stage}/{key} under {self.url}"]
        except ArtifactCorruptError as exc:
            return [str(exc)]
        problems: list[str] = []
        if man.key != key or man.stage != stage:
            problems.append(f"manifest names {man.stage}/{man.key}, folder is {stage}/{key}")
        base = self._join(stage, key)
        for rel, entry in man.files.items():
            path = f"{base}/{rel}"
            try:
                size = self.fs.size(path)
            except FileNotFoundError:
                problems.append(f"missing file {rel}")
                continue
            if size != entry.size:
                problems.append(f"{rel}: size {size} != manifest {entry.size}")
            elif deep and sha256_file(path, None if self.is_local else self.fs) != entry.sha256:
                problems.append(f"{rel}: sha256 mismatch (file changed or corrupt)")
        return problems

    def is_valid(self, stage: str, key: str, deep: bool = True) -> bool:
        return self.exists(stage, key) and not self.verify(stage, key, deep=deep)

    def _stages(self) -> list[str]:
        return sorted(
            e["base"]
            for e in self._ls(self.root)
            if e.get("type") == "directory"
            and e["base"] not in (STAGING, RUNS)
            and not e["base"].startswith(".")
        )

    def entries(self, stage: str | None = None) -> list[ArtifactEntry]:
        """Every key folder (optionally of one stage): readable ones newest first, then corrupt ones
        (manifest missing, not JSON or not of the schema; ``problem`` says which)."""
        good: list[ArtifactEntry] = []
        bad: list[ArtifactEntry] = []
        for st in [stage] if stage else self._stages():
            for e in self._ls(self._join(st)):
                if e.get("type") != "directory":
                    continue
                key = e["base"]
                try:
                    good.append(ArtifactEntry(st, key, self.manifest(st, key)))
                except ArtifactNotFoundError:
                    bad.append(
                        ArtifactEntry(
                            st, key, None, f"{MANIFEST} is missing (deleted or an interrupted upload)"
                        )
                    )
                except ArtifactCorruptError as exc:
                    bad.append(ArtifactEntry(st, key, None, str(exc)))
        good.sort(key=lambda a: a.manifest.created if a.manifest else "", reverse=True)
        return good + sorted(bad, key=lambda a: (a.stage, a.key))

    def list(self, stage: str | None = None) -> list[Manifest]:
        """Manifests of all readable published artifacts (optionally of one stage), newest first
        (``entries`` also lists the corrupt ones)."""
        return [e.manifest for e in self.entries(stage) if e.manifest is not None]

    def find_entry(self, key_prefix: str) -> ArtifactEntry:
        """The unique key folder whose key starts with ``key_prefix`` (``stage/prefix`` too), corrupt or not."""
        stage = None
        if "/" in key_prefix:
            stage, key_prefix = key_prefix.split("/", 1)
        hits = [e for e in self.entries(stage) if e.key.startswith(key_prefix)]
        if not hits:
            raise ArtifactNotFoundError(f"no artifact key starts with {key_prefix!r} under {self.url}")
        if len(hits) > 1:
            raise ValueError(f"key prefix {key_prefix!r} is ambiguous: {[e.short for e in hits]}")
        return hits[0]

    def resolve(self, text: str, stage: str | None = None) -> ArtifactRef:
        """An artifact by a reference a person can type: ``<stage>:latest`` (the newest readable one of that stage),
        ``<stage>:<key prefix>``, ``<stage>/<key prefix>`` or a bare unique key prefix; ``stage`` (when given) is
        the stage the caller needs, checked. Errors are one line naming the store and what to run."""
        want, ref, named = stage, text.strip(), None
        for sep in (":", "/"):
            if sep in ref:
                named, ref = ref.split(sep, 1)
                if want and named != want:
                    raise ValueError(f"{text!r} names a {named!r} artifact; this option takes a {want!r} one")
                want = named
                break
        if ref == "latest":
            if not want:
                raise ValueError(f"{text!r}: say which stage, e.g. objects:latest")
            newest = self.list(want)
            if not newest:
                raise ArtifactNotFoundError(
                    f"no published {want!r} artifact in {self.url}; make one with `padhoi stage {want}`"
                )
            return self.ref(want, newest[0].key)
        entry = self.find_entry(f"{named}/{ref}" if named else ref)
        if want and entry.stage != want:
            raise ValueError(f"{text!r} is a {entry.stage!r} artifact; this option takes a {want!r} one")
        return self.ref(entry.stage, entry.key)

    def find(self, key_prefix: str) -> Manifest:
        """The manifest of the unique artifact whose key starts with ``key_prefix`` (``stage/prefix`` too)."""
        entry = self.find_entry(key_prefix)
        if entry.manifest is None:
            raise ArtifactCorruptError(f"artifact {entry.stage}/{entry.key} is corrupt: {entry.problem}")
        return entry.manifest

    def lineage(self, stage: str, key: str) -> dict[str, Any]:
        """Nested {stage, key, figures, upstream: [...]} tree of an artifact's provenance."""
        man = self.manifest(stage, key)
        ups = []
        for s, k in sorted(man.upstream.items()):
            if not self.exists(s, k):
                ups.append({"stage": s, "key": k, "missing": True})
                continue
            try:
                ups.append(self.lineage(s, k))
            except ArtifactCorruptError as exc:
                ups.append({"stage": s, "key": k, "corrupt": str(exc)})
        return {"stage": stage, "key": key, "created": man.created, "figures": man.figures, "upstream": ups}

    def verify_all(self, deep: bool = True) -> dict[str, list[str]]:
        """``stage/key`` -> problems (empty = healthy) of every key folder, corrupt ones included.

        Refuses a root that is not a store (``ensure_store``)."""
        self.ensure_store()
        return {
            f"{e.stage}/{e.key}": (
                self.verify(e.stage, e.key, deep=deep) if e.problem is None else [e.problem]
            )
            for e in self.entries()
        }

    # ------------------------------------------------------------------ writing
    def staging_dir(self) -> Path:
        """A fresh local folder for a stage to write into (inside the root when local, so rename is atomic)."""
        if self.is_local:
            self.ensure_store(create=True)
            path = Path(self.root) / STAGING / uuid.uuid4().hex
        else:
            path = Path(tempfile.mkdtemp(prefix="padhoi-staging-"))
        path.mkdir(parents=True, exist_ok=True)
        return path

    def publish(
        self,
        staging: Path,
        *,
        stage: str,
        key: str,
        schema_version: int,
        config: dict[str, Any],
        upstream: dict[str, str],
        code_version: str,
        figures: dict[str, Any] | None = None,
        duration_s: float = 0.0,
    ) -> ArtifactRef:
        """Hash the staged files, write the manifest and make the artifact visible atomically."""
        self.ensure_store(create=True)
        staging = Path(staging)
        if (staging / MANIFEST).exists():
            raise ValueError(f"stage {stage!r} wrote a file named {MANIFEST}; that name is reserved")
        files = {
            p.relative_to(staging).as_posix(): FileEntry(size=p.stat().st_size, sha256=sha256_file(p))
            for p in sorted(staging.rglob("*"))
            if p.is_file()
        }
        man = Manifest(
            key=key,
            stage=stage,
            schema_version=schema_version,
            config=config,
            upstream=dict(upstream),
            code_version=code_version,
            created=_now(),
            duration_s=round(duration_s, 3),
            files=files,
            figures=json.loads(canonical_json(figures or {})),
        )
        (staging / MANIFEST).write_text(json.dumps(man.model_dump(mode="json"), indent=2, sort_keys=True))
        target = self.artifact_path(stage, key)
        if self.is_valid(stage, key):  # same key = same recipe, and a reader may hold the published copy
            self.discard(staging)
            return self.ref(stage, key)
        if self.is_local:
            Path(target).parent.mkdir(parents=True, exist_ok=True)
            if Path(target).exists():  # stale or corrupt copy: replace it
                trash = Path(self.root) / STAGING / f"trash-{uuid.uuid4().hex}"
                os.rename(target, trash)
                shutil.rmtree(trash, ignore_errors=True)
            os.rename(staging, target)
        else:
            if self.fs.exists(target):
                self.fs.rm(target, recursive=True)
            for rel in files:
                self.fs.put_file(str(staging / rel), f"{target}/{rel}")
            self.fs.put_file(str(staging / MANIFEST), f"{target}/{MANIFEST}")  # last: marks complete
            shutil.rmtree(staging, ignore_errors=True)
        return self.ref(stage, key)

    @contextmanager
    def key_lock(self, stage: str, key: str) -> Iterator[None]:
        """Hold the exclusive lock of ``(stage, key)`` for the block (blocks while another run holds it), so that one
        run computes and publishes a key and the others then reuse it. Local roots: ``flock`` on
        ``runs/<stage>-<key>.lock`` (works across threads and processes on one machine, and on NFS with lockd);
        remote fsspec roots: no lock (documented in the module)."""
        if not self.is_local:
            yield
            return
        import fcntl

        self.ensure_store(create=True)
        path = Path(self.root) / RUNS / f"{stage}-{key}{LOCK_SUFFIX}"
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "a+") as fh:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh.fileno(), fcntl.LOCK_UN)

    def discard(self, staging: Path) -> None:
        shutil.rmtree(staging, ignore_errors=True)

    # ------------------------------------------------------------------ reading
    def open_local(self, ref: ArtifactRef, verify: bool = True) -> Path:
        """A local folder holding the artifact's files; verifies against the manifest first."""
        if verify:
            problems = self.verify(ref.stage, ref.key)
            if problems:
                raise ArtifactCorruptError(
                    f"artifact {ref.short} failed verification: " + "; ".join(problems)
                )
        if self.is_local:
            return Path(self.artifact_path(ref.stage, ref.key))
        local = self.cache_dir / ref.stage / ref.key
        if not (local / MANIFEST).exists():
            tmp = local.with_name(local.name + f".part-{uuid.uuid4().hex[:8]}")
            self.fs.get(self.artifact_path(ref.stage, ref.key), str(tmp), recursive=True)
            try:
                tmp.rename(local)
            except OSError:  # another reader (thread, process) cached it first: same key, same files
                shutil.rmtree(tmp, ignore_errors=True)
                if not (local / MANIFEST).exists():
                    raise
        return local

    # ------------------------------------------------------------------ runs and leases
    def remove(self, stage: str, key: str) -> None:
        self.ensure_store()
        self.fs.rm(self.artifact_path(stage, key), recursive=True)

    def record_run(self, name: str, refs: dict[str, ArtifactRef], info: dict[str, Any] | None = None) -> str:
        """Pin a run's final artifacts (gc keeps everything reachable from run records)."""
        self.ensure_store(create=True)
        rec = {
            "name": name,
            "created": _now(),
            "artifacts": {s: r.key for s, r in refs.items()},
            "info": info or {},
        }
        path = self._join(RUNS, f"{name}.json")
        self._write_json(path, rec)
        return path

    def runs(self) -> list[dict[str, Any]]:
        """Run records, newest first; an unreadable record raises ``ArtifactCorruptError`` naming it."""
        out = []
        for e in self._ls(self._join(RUNS)):
            if not e["base"].endswith(".json"):
                continue
            path = self._join(RUNS, e["base"])
            try:
                with self.fs.open(path, "r") as f:
                    rec = json.load(f)
                if not isinstance(rec.get("artifacts"), dict) or not isinstance(rec.get("created"), str):
                    raise ValueError("needs 'artifacts' (stage -> key) and 'created'")
            except (ValueError, AttributeError) as exc:
                raise ArtifactCorruptError(
                    f"{path}: run record is unreadable ({exc}); fix or delete it (gc keeps what it pins)"
                ) from None
            out.append(rec)
        return sorted(out, key=lambda r: r["created"], reverse=True)

    def lease(self, run_id: str | None = None, info: dict[str, Any] | None = None) -> RunLease:
        """Register a run as in progress (``runs/<run_id>.inprogress``); release it when the run ends."""
        self.ensure_store(create=True)
        run_id = run_id or f"{_dt.datetime.now(_dt.UTC).strftime('%Y%m%dT%H%M%S%f')}-{uuid.uuid4().hex[:8]}"
        return RunLease(self, run_id, info)

    def leases(self) -> list[dict[str, Any]]:
        """In-progress registrations, each with ``stale`` and ``path``. Stale: the pid is dead on this host, or the
        last heartbeat (``heartbeat_ts``, else the file's mtime) is older than ``LEASE_EXPIRY_S``. An unreadable
        lease counts as live until it expires, started at its file's mtime (or now)."""
        host, now = socket.gethostname(), time.time()
        out = []
        for e in self._ls(self._join(RUNS)):
            if not e["base"].endswith(LEASE_SUFFIX):
                continue
            path = self._join(RUNS, e["base"])
            mtime = self._mtime(e)
            try:
                with self.fs.open(path, "r") as f:
                    data = dict(json.load(f))
                pid, lease_host = int(data["pid"]), str(data["host"])
                started = float(data.get("started_ts") or _iso_to_ts(data.get("started")) or now)
                beat = float(data.get("heartbeat_ts") or mtime or started)
            except (OSError, ValueError, TypeError, KeyError):
                data, pid, lease_host = {"run_id": e["base"][: -len(LEASE_SUFFIX)]}, -1, ""
                started = beat = mtime or now
            stale = (lease_host == host and not _pid_alive(pid)) or now - beat > LEASE_EXPIRY_S
            out.append({**data, "started_ts": started, "stale": stale, "path": path})
        return sorted(out, key=lambda d: d["started_ts"])

    # ------------------------------------------------------------------ gc
    def _protection(self, keep_runs: int | None) -> tuple[set[tuple[str, str]], set[str], float | None]:
        """(live artifacts, live staging names, cutoff time) from run records and live leases."""
        live_leases = [d for d in self.leases() if not d["stale"]]
        roots = [(s, k) for r in self.runs()[:keep_runs] for s, k in r["artifacts"].items()]
        roots += [(str(a[0]), str(a[1])) for d in live_leases for a in d.get("artifacts", [])]
        staging = {str(n) for d in live_leases for n in d.get("staging", [])}
        cutoff = min(d["started_ts"] for d in live_leases) - LEASE_SLACK_S if live_leases else None
        live: set[tuple[str, str]] = set()
        stack = list(roots)
        while stack:
            s, k = stack.pop()
            if (s, k) in live:
                continue
            live.add((s, k))
            try:
                stack.extend(self.manifest(s, k).upstream.items())
            except (ArtifactNotFoundError, ArtifactCorruptError):
                continue  # a corrupt pinned artifact: kept, its upstream unknown (it will be recomputed)
        return live, staging, cutoff

    def gc(self, keep_runs: int | None = None, dry_run: bool = False) -> list[str]:
        """Delete artifacts not reachable from the newest ``keep_runs`` run records (all if None) or a
        live lease, corrupt key folders, leftover staging folders and stale leases; never anything
        newer than the oldest live lease's start. Returns what was (or would be) removed (``stage/key``,
        ``.staging/<name>``, ``runs/<id>.inprogress``). Refuses a root that is not a store."""
        if keep_runs is not None and keep_runs < 1:
            raise ValueError(f"keep_runs must be >= 1 (got {keep_runs}); omit it to keep every recorded run")
        self.ensure_store()

        def candidates(live: set[tuple[str, str]], staging: set[str], cutoff: float | None) -> list[str]:
            def fresh(e: dict[str, Any], created: float | None = None) -> bool:
                if cutoff is None:
                    return False
                t = max((x for x in (self._mtime(e), created) if x is not None), default=None)
                return t is None or t >= cutoff  # unknown age while a run is in flight: keep

            out = []
            for st in [STAGING, *self._stages()]:
                for e in self._ls(self._join(st)):
                    name = e["base"]
                    if st == STAGING:
                        if name not in staging and not fresh(e):
                            out.append(f"{st}/{name}")
                        continue
                    if e.get("type") != "directory" or (st, name) in live:
                        continue
                    try:
                        created = _iso_to_ts(self.manifest(st, name).created)
                    except (ArtifactNotFoundError, ArtifactCorruptError):
                        created = None
                    if not fresh(e, created):
                        out.append(f"{st}/{name}")
            return out

        first = candidates(*self._protection(keep_runs))
        stale = [d for d in self.leases() if d["stale"]]
        # the world may have moved since (a run started): re-read the leases and keep the intersection
        removed = sorted(set(first) & set(candidates(*self._protection(keep_runs)))) if first else []
        removed += [f"{RUNS}/{Path(d['path']).name}" for d in stale]
        if not dry_run:
            for rel in removed:
                try:
                    self.fs.rm(self._join(*rel.split("/")), recursive=True)
                except FileNotFoundError:
                    continue  # removed concurrently (e.g. a publish's trash folder)
        return removed
