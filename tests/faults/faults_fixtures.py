"""Helpers of the fault tests (imported by the test modules; fixtures live in conftest.py)."""

from __future__ import annotations

from pathlib import Path

from storage import ArtifactRef, ArtifactStore


def publish(
    store: ArtifactStore, stage: str, key: str, payload: bytes = b"hello", upstream: dict | None = None
) -> ArtifactRef:
    """Publish a one-file artifact ``stage/key`` (``data.bin``) into ``store``."""
    staging = store.staging_dir()
    (staging / "data.bin").write_bytes(payload)
    return store.publish(
        staging,
        stage=stage,
        key=key,
        schema_version=1,
        config={"a": 1},
        upstream=upstream or {},
        code_version="abc",
        figures={"n": 1},
    )


def assert_untouched(files: dict[Path, bytes]) -> None:
    """Every file still exists with its original bytes."""
    for p, data in files.items():
        assert p.read_bytes() == data, f"{p} was changed or deleted"
