"""Content-addressed artifact store and dataset I/O. Knows nothing of HOI or Prefect."""

from storage.hashing import artifact_key, canonical_json, code_version, sha256_file
from storage.store import (
    ArtifactCorruptError,
    ArtifactEntry,
    ArtifactNotFoundError,
    ArtifactRef,
    ArtifactStore,
    Manifest,
    NotAStoreError,
    RunLease,
)

__all__ = [
    "ArtifactCorruptError",
    "ArtifactEntry",
    "ArtifactNotFoundError",
    "ArtifactRef",
    "ArtifactStore",
    "Manifest",
    "NotAStoreError",
    "RunLease",
    "artifact_key",
    "canonical_json",
    "code_version",
    "sha256_file",
]
