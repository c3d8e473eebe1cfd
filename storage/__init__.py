"""Content-addressed artifact store and dataset I/O. Knows nothing of HOI or Prefect."""

from storage.hashing import artifact_key, canonical_json, code_version, sha256_file
from storage.store import ArtifactCorruptError, ArtifactNotFoundError, ArtifactRef, ArtifactStore, Manifest

__all__ = [
    "ArtifactCorruptError",
    "ArtifactNotFoundError",
    "ArtifactRef",
    "ArtifactStore",
    "Manifest",
    "artifact_key",
    "canonical_json",
    "code_version",
    "sha256_file",
]
