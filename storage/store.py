"""Content-addressed artifact store.

Layout: ``<root>/<stage>/<key>/manifest.json`` plus the artifact's files. The manifest records
each file's size and sha256, the config and upstream keys that made it, and the stage's figures.

Publishing is atomic. On a local root the artifact is written into ``<root>/.staging/<uuid>/``
and renamed into place, so a half-written artifact is never visible. On a remote fsspec root
(``s3://…``) files are uploaded first and ``manifest.json`` last: an artifact exists only once
its manifest does. Reads verify sizes and hashes against the manifest.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
import tempfile
import uuid
from pathlib import Path
from typing import Any

import fsspec
from pydantic import BaseModel, ConfigDict, Field

from storage.hashing import canonical_json, sha256_file

MANIFEST = "manifest.json"
STAGING = ".staging"
RUNS = "runs"


class ArtifactNotFoundError(FileNotFoundError):
    """The requested artifact has no published manifest."""


class ArtifactCorruptError(RuntimeError):
    """An artifact's files disagree with its manifest."""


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


class ArtifactStore:
    """Content-addressed store on a local folder or any fsspec URL."""

    def __init__(self, root: str | Path, cache_dir: str | Path | None = None) -> None:
        root = str(root)
        self.fs, path = fsspec.core.url_to_fs(root)
        self.is_local = "file" in (
            self.fs.protocol if isinstance(self.fs.protocol, tuple) else (self.fs.protocol,)
        )
        if self.is_local:
            path = str(Path(path).resolve())
            Path(path).mkdir(parents=True, exist_ok=True)
        self.root = path.rstrip("/")
        self.url = root if not self.is_local else self.root
        self.cache_dir = Path(cache_dir) if cache_dir else Path(tempfile.gettempdir()) / "artifact-cache"

    # ------------------------------------------------------------------ paths
    def _join(self, *parts: str) -> str:
        return "/".join([self.root, *parts])

    def artifact_path(self, stage: str, key: str) -> str:
        return self._join(stage, key)

    def ref(self, stage: str, key: str) -> ArtifactRef:
        return ArtifactRef(stage=stage, key=key, root=self.url)

    # ------------------------------------------------------------------ queries
    def exists(self, stage: str, key: str) -> bool:
        """True when a manifest is published (files not re-hashed; use ``verify`` for that)."""
        return self.fs.exists(self._join(stage, key, MANIFEST))

    def manifest(self, stage: str, key: str) -> Manifest:
        path = self._join(stage, key, MANIFEST)
        try:
            with self.fs.open(path, "r") as f:
                data = json.load(f)
        except FileNotFoundError as exc:
            raise ArtifactNotFoundError(f"no artifact {stage}/{key} under {self.url}") from exc
        except json.JSONDecodeError as exc:
            raise ArtifactCorruptError(f"{path}: manifest is not valid JSON ({exc})") from exc
        return Manifest.model_validate(data)

    def verify(self, stage: str, key: str, deep: bool = True) -> list[str]:
        """Problems found (empty = healthy): missing/extra files, size or sha256 mismatches."""
        try:
            man = self.manifest(stage, key)
        except (ArtifactNotFoundError, ArtifactCorruptError) as exc:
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

    def list(self, stage: str | None = None) -> list[Manifest]:
        """Manifests of all published artifacts (optionally of one stage), newest first."""
        out: list[Manifest] = []
        stages = (
            [stage]
            if stage
            else [
                Path(p).name
                for p in self.fs.ls(self.root, detail=False)
                if Path(p).name not in (STAGING, RUNS) and self.fs.isdir(p)
            ]
        )
        for st in stages:
            sdir = self._join(st)
            if not self.fs.exists(sdir):
                continue
            for p in self.fs.ls(sdir, detail=False):
                key = Path(p).name
                if self.exists(st, key):
                    try:
                        out.append(self.manifest(st, key))
                    except ArtifactCorruptError:
                        continue
        return sorted(out, key=lambda m: m.created, reverse=True)

    def find(self, key_prefix: str) -> Manifest:
        """The unique artifact whose key starts with ``key_prefix`` (accepts ``stage/prefix`` too)."""
        stage = None
        if "/" in key_prefix:
            stage, key_prefix = key_prefix.split("/", 1)
        hits = [m for m in self.list(stage) if m.key.startswith(key_prefix)]
        if not hits:
            raise ArtifactNotFoundError(f"no artifact key starts with {key_prefix!r} under {self.url}")
        if len(hits) > 1:
            raise ValueError(
                f"key prefix {key_prefix!r} is ambiguous: {[m.stage + '/' + m.key[:12] for m in hits]}"
            )
        return hits[0]

    def lineage(self, stage: str, key: str) -> dict[str, Any]:
        """Nested {stage, key, figures, upstream: [...]} tree of an artifact's provenance."""
        man = self.manifest(stage, key)
        return {
            "stage": stage,
            "key": key,
            "created": man.created,
            "figures": man.figures,
            "upstream": [
                self.lineage(s, k) if self.exists(s, k) else {"stage": s, "key": k, "missing": True}
                for s, k in sorted(man.upstream.items())
            ],
        }

    # ------------------------------------------------------------------ writing
    def staging_dir(self) -> Path:
        """A fresh local folder for a stage to write into (inside the root when local, so rename is atomic)."""
        if self.is_local:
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
            created=_dt.datetime.now(_dt.UTC).isoformat(),
            duration_s=round(duration_s, 3),
            files=files,
            figures=json.loads(canonical_json(figures or {})),
        )
        (staging / MANIFEST).write_text(json.dumps(man.model_dump(mode="json"), indent=2, sort_keys=True))
        target = self.artifact_path(stage, key)
        if self.is_local:
            Path(target).parent.mkdir(parents=True, exist_ok=True)
            if Path(target).exists():  # stale/corrupt copy, or a concurrent writer: replace it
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
            tmp.rename(local)
        return local

    # ------------------------------------------------------------------ maintenance
    def remove(self, stage: str, key: str) -> None:
        self.fs.rm(self.artifact_path(stage, key), recursive=True)

    def record_run(self, name: str, refs: dict[str, ArtifactRef], info: dict[str, Any] | None = None) -> str:
        """Pin a run's final artifacts (gc keeps everything reachable from run records)."""
        rec = {
            "name": name,
            "created": _dt.datetime.now(_dt.UTC).isoformat(),
            "artifacts": {s: r.key for s, r in refs.items()},
            "info": info or {},
        }
        path = self._join(RUNS, f"{name}.json")
        self.fs.makedirs(self._join(RUNS), exist_ok=True)
        with self.fs.open(path, "w") as f:
            f.write(json.dumps(rec, indent=2, sort_keys=True))
        return path

    def runs(self) -> list[dict[str, Any]]:
        rdir = self._join(RUNS)
        if not self.fs.exists(rdir):
            return []
        out = []
        for p in self.fs.ls(rdir, detail=False):
            if p.endswith(".json"):
                with self.fs.open(p, "r") as f:
                    out.append(json.load(f))
        return sorted(out, key=lambda r: r["created"], reverse=True)

    def gc(self, keep_runs: int | None = None, dry_run: bool = False) -> list[str]:
        """Delete artifacts not reachable from the newest ``keep_runs`` run records (all if None),
        plus leftover staging folders. Returns what was (or would be) removed, as ``stage/key``."""
        roots = self.runs()[: keep_runs if keep_runs is not None else None]
        live: set[tuple[str, str]] = set()
        stack = [(s, k) for r in roots for s, k in r["artifacts"].items()]
        while stack:
            s, k = stack.pop()
            if (s, k) in live:
                continue
            live.add((s, k))
            if self.exists(s, k):
                stack.extend(self.manifest(s, k).upstream.items())
        removed = []
        for st in [Path(p).name for p in self.fs.ls(self.root, detail=False) if self.fs.isdir(p)]:
            if st in (RUNS,):
                continue
            for p in self.fs.ls(self._join(st), detail=False):
                key = Path(p).name
                if st == STAGING or (st, key) not in live:
                    removed.append(f"{st}/{key}")
                    if not dry_run:
                        self.fs.rm(p, recursive=True)
        return removed
