"""Surface the reports a stage wrote as Prefect UI artifacts (markdown and tables).

Convention, needing nothing from the stages: a top-level ``*.md`` file in an artifact becomes a
markdown artifact; a top-level ``*.json`` holding a list of flat records, or a dict of equal-length
lists (e.g. a loss curve), becomes a table (long tables are evenly subsampled to ``MAX_ROWS``).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from prefect.artifacts import create_markdown_artifact, create_table_artifact

MAX_ROWS = 200
MAX_BYTES = 2_000_000


def _artifact_key(stage: str, stem: str) -> str:
    return re.sub(r"[^a-z0-9-]+", "-", f"{stage}-{stem}".lower()).strip("-")


def _as_rows(data: Any) -> list[dict[str, Any]] | None:
    if isinstance(data, list) and data and all(isinstance(r, dict) for r in data):
        rows = data
    elif isinstance(data, dict) and data and all(isinstance(v, list) for v in data.values()):
        lengths = {len(v) for v in data.values()}
        if len(lengths) != 1 or not lengths.pop():
            return None
        rows = [dict(zip(data, vals, strict=False)) for vals in zip(*data.values(), strict=False)]
    else:
        return None
    flat = [{k: v for k, v in r.items() if isinstance(v, (int, float, str, bool)) or v is None} for r in rows]
    if not any(flat):
        return None
    if len(flat) > MAX_ROWS:
        step = len(flat) / MAX_ROWS
        flat = [flat[int(i * step)] for i in range(MAX_ROWS)] + [flat[-1]]
    return flat


def publish_stage_reports(stage: str, artifact_dir: Path) -> list[str]:
    """Create Prefect artifacts for the stage's reports; returns the artifact keys made."""
    made: list[str] = []
    for path in sorted(artifact_dir.glob("*.md")):
        if path.stat().st_size <= MAX_BYTES:
            key = _artifact_key(stage, path.stem)
            create_markdown_artifact(markdown=path.read_text(), key=key, description=f"{stage}: {path.name}")
            made.append(key)
    for path in sorted(artifact_dir.glob("*.json")):
        if path.stat().st_size > MAX_BYTES:
            continue
        try:
            rows = _as_rows(json.loads(path.read_text()))
        except (json.JSONDecodeError, UnicodeDecodeError):
            continue
        if rows:
            key = _artifact_key(stage, path.stem)
            create_table_artifact(table=rows, key=key, description=f"{stage}: {path.name}")
            made.append(key)
    return made
