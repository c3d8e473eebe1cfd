"""Where padhoi keeps caches that outlive a run (anny rig, checkpoints, text embeddings) and reads its profiles."""

from __future__ import annotations

import os
from pathlib import Path


def cache_root() -> Path:
    """``$PADHOI_CACHE_DIR`` if set, else ``~/.cache/padhoi``."""
    root = os.environ.get("PADHOI_CACHE_DIR")
    return Path(root).expanduser() if root else Path.home() / ".cache" / "padhoi"


CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"
"""Profiles (``<name>.toml``) and expert training recipes (``experts/<name>.toml``)."""
