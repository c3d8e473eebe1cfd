"""Parquet tables (pyarrow) on local paths or fsspec URLs: atomic local writes, filtered reads."""

from __future__ import annotations

import os
import uuid
from collections.abc import Mapping, Sequence
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from storage.urls import filesystem, is_local, local_path


def write_parquet(
    url: str | os.PathLike,
    table: pa.Table | Mapping[str, Sequence] | Sequence[Mapping[str, Any]],
    *,
    schema: pa.Schema | None = None,
    metadata: Mapping[str, str] | None = None,
    storage_options: dict | None = None,
) -> str:
    """Write a Parquet table from a ``pa.Table``, a column dict or a list of row dicts.

    ``schema`` fixes column types (recommended, so an empty table keeps its columns); ``metadata``
    goes into the file's key-value metadata. Local writes go to a temp file and are renamed.
    """
    if isinstance(table, pa.Table):
        t = table.cast(schema) if schema is not None else table
    elif isinstance(table, Mapping):
        t = pa.table(dict(table), schema=schema)
    else:
        rows = list(table)
        t = pa.Table.from_pylist(rows, schema=schema) if rows or schema is not None else pa.table({})
    if metadata:
        t = t.replace_schema_metadata(
            {**(t.schema.metadata or {}), **{str(k): str(v) for k, v in metadata.items()}}
        )
    if is_local(url):
        path = local_path(url)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.parent / f".{path.name}.tmp-{uuid.uuid4().hex[:8]}"
        pq.write_table(t, tmp)
        os.replace(tmp, path)
    else:
        fs, p = filesystem(url, storage_options)
        with fs.open(p, "wb") as fh:
            pq.write_table(t, fh)
    return str(url)


def read_parquet(
    url: str | os.PathLike,
    columns: Sequence[str] | None = None,
    filters: Any = None,
    storage_options: dict | None = None,
) -> pa.Table:
    """Read a Parquet table (``filters`` in pyarrow DNF form, e.g. ``[("source", "=", "sim")]``)."""
    fs, p = filesystem(url, storage_options)
    if not fs.exists(p):
        raise FileNotFoundError(f"Parquet table {url} does not exist")
    return pq.read_table(p, columns=list(columns) if columns else None, filters=filters, filesystem=fs)


def parquet_metadata(url: str | os.PathLike, storage_options: dict | None = None) -> dict[str, str]:
    """The key-value metadata of a Parquet file (decoded to str)."""
    fs, p = filesystem(url, storage_options)
    with fs.open(p, "rb") as fh:
        md = pq.read_schema(fh).metadata or {}
    return {k.decode(): v.decode() for k, v in md.items() if not k.startswith(b"ARROW")}
