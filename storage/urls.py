"""URL helpers shared by the store modules: local paths or any fsspec URL."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import fsspec


def is_local(url: str | os.PathLike) -> bool:
    """True for plain paths and ``file://`` URLs."""
    s = str(url)
    return "://" not in s or s.startswith("file://")


def local_path(url: str | os.PathLike) -> Path:
    s = str(url)
    return Path(s[len("file://") :] if s.startswith("file://") else s)


def filesystem(url: str | os.PathLike, storage_options: dict | None = None) -> tuple[Any, str]:
    """(fsspec filesystem, path within it) for a local path or URL."""
    if is_local(url):
        return fsspec.filesystem("file"), str(local_path(url).absolute())
    return fsspec.core.url_to_fs(str(url), **(storage_options or {}))
