"""`objects` CLI: build a library folder, list one, compute BPS features for a new mesh.

python -m typer padhoi.objects.cli run build OUT_DIR [--config objects.toml] [--seed 3]
python -m typer padhoi.objects.cli run show LIBRARY_DIR
python -m typer padhoi.objects.cli run bps MESH --library LIBRARY_DIR --out feats.npy
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from padhoi.artifacts import artifact_option, artifact_parser
from padhoi.objects.configuration_objects import ObjectsConfig

app = typer.Typer(help="Object library: procedural families, real meshes, SDF and BPS.", no_args_is_help=True)
console = Console()


def _read_config(path: Path | None, seed: int | None) -> ObjectsConfig:
    data: dict = {}
    if path is not None:
        if not path.is_file():
            raise typer.BadParameter(f"--config: {path} does not exist")
        text = path.read_text()
        data = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
        data = data.get("objects", data)  # a root profile or the section alone
    if seed is not None:
        data["seed"] = seed
    return ObjectsConfig.model_validate(data)


@app.command()
def build(
    out_dir: Path = typer.Argument(..., help="empty or new folder for the library files"),
    config: Path | None = typer.Option(
        None, "--config", help="TOML/JSON with an [objects] section (or the section alone)"
    ),
    seed: int | None = typer.Option(None, "--seed", help="override objects.seed"),
) -> None:
    """Build the object library into OUT_DIR (same files as the `objects` stage)."""
    cfg = _read_config(config, seed)
    if out_dir.exists() and any(out_dir.iterdir()):
        raise typer.BadParameter(f"OUT_DIR: {out_dir} is not empty; pick a new folder")
    with Progress(console=console) as bar:
        task = bar.add_task("objects", total=1.0)
        from padhoi.objects.library import build_library, write_library  # heavy: trimesh, torch

        library = build_library(cfg, progress=lambda f, m: bar.update(task, completed=f, description=m))
    write_library(library, out_dir)
    console.print(f"wrote {len(library)} objects to {out_dir}")


@app.command()
def show(
    library_dir: Path = typer.Argument(
        ...,
        help="objects artifact: folder, objects:latest or key prefix (padhoi artifacts ls)",
        parser=artifact_parser("objects", as_path=True),
    ),
) -> None:
    """List the objects of a library (verifies the folder)."""
    from padhoi.objects.library import load_library

    library = load_library(library_dir)
    table = Table(title=f"{len(library)} objects")
    for col in ("id", "family", "split", "sdf", "extents m", "mass kg", "boxes", "watertight"):
        table.add_column(col)
    for a in library:
        table.add_row(
            a.object_id,
            a.family,
            a.split,
            a.sdf_kind,
            " ".join(f"{v:.2f}" for v in a.extents),
            f"{a.mass_kg:.1f}",
            str(len(a.primitives)),
            str(a.watertight),
        )
    console.print(table)


@app.command()
def bps(
    mesh: Path = typer.Argument(..., help="OBJ/PLY/GLB/STL mesh, metres unless --scale"),
    library: Path = artifact_option("objects", "objects artifact whose BPS basis to use", "--library"),
    out: Path = typer.Option(..., "--out", help="output .npy, (P, 3) float32"),
    scale: float = typer.Option(1.0, "--scale", help="mesh unit -> metres"),
) -> None:
    """Compute BPS features of a new mesh with a library's basis."""
    from padhoi.objects.bps import bps_features
    from padhoi.objects.library import load_library, load_mesh

    basis = load_library(library).bps_basis
    loaded = load_mesh(mesh, scale, field_name="MESH")
    features = bps_features(loaded, basis)
    np.save(out, features)
    console.print(f"{mesh.name}: extents {np.round(loaded.extents, 3).tolist()} m -> {out} {features.shape}")
