"""Canonical JSON, file hashing, code versions and artifact keys."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

_CHUNK = 1 << 20


def _normalise(obj: Any) -> Any:
    """Turn obj into plain JSON types with a single spelling for each value."""
    if hasattr(obj, "model_dump"):  # pydantic models
        return _normalise(obj.model_dump(mode="json"))
    if isinstance(obj, Mapping):
        return {str(k): _normalise(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_normalise(v) for v in obj]
    if isinstance(obj, float):
        if not math.isfinite(obj):
            raise ValueError(f"non-finite float {obj!r} cannot be hashed canonically")
        return int(obj) if obj.is_integer() and abs(obj) < 2**53 else obj
    if isinstance(obj, Path):
        return str(obj)
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    raise TypeError(f"cannot canonicalise object of type {type(obj).__name__}")


def canonical_json(obj: Any) -> str:
    """Deterministic JSON: sorted keys, no whitespace, UTF-8, integral floats written as ints."""
    return json.dumps(_normalise(obj), sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | Path, fs: Any = None) -> str:
    """sha256 of a local file, or of a file on an fsspec filesystem when ``fs`` is given."""
    h = hashlib.sha256()
    opener = fs.open if fs is not None else open
    with opener(str(path), "rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


LARGE_FILE_BYTES = 64 << 20


def file_fingerprint(path: str | Path) -> str:
    """Content fingerprint of an input file: sha256 below 64 MiB, else size + mtime (hashing GBs
    of mocap on every run would cost more than the stage)."""
    p = Path(path)
    st = p.stat()
    if st.st_size <= LARGE_FILE_BYTES:
        return "sha256:" + sha256_file(p)
    return f"stat:{st.st_size}:{st.st_mtime_ns}"


def _module_files(name: str) -> list[Path]:
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None and not spec.submodule_search_locations:
        raise ModuleNotFoundError(f"code module {name!r} not found (listed in a StageSpec.code_modules)")
    if spec.submodule_search_locations:  # a package: every .py below it
        files: list[Path] = []
        for loc in spec.submodule_search_locations:
            files.extend(p for p in Path(loc).rglob("*.py") if "__pycache__" not in p.parts)
        return sorted(files)
    return [Path(spec.origin)]


def code_version(modules: Iterable[str]) -> str:
    """Hash of the source of the given modules/packages (file names + contents), order-independent."""
    h = hashlib.sha256()
    for name in sorted(set(modules)):
        for path in _module_files(name):
            h.update(f"{name}:{path.name}:".encode())
            h.update(hashlib.sha256(path.read_bytes()).digest())
    return h.hexdigest()[:16]


def artifact_key(
    stage: str,
    schema_version: int,
    config: Any,
    upstream_keys: Mapping[str, str],
    code_ver: str,
) -> str:
    """sha256 of canonical JSON of {stage, schema version, config, sorted upstream keys, code version}."""
    payload = {
        "stage": stage,
        "schema_version": schema_version,
        "config": config,
        "upstream": dict(sorted(upstream_keys.items())),
        "code_version": code_ver,
    }
    return sha256_bytes(canonical_json(payload).encode())
