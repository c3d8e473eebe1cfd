"""``padhoi export``: motion records (a motions / retarget / refine artifact or a records folder) to npz, bvh or csv."""

from __future__ import annotations

from pathlib import Path

import typer

app = typer.Typer(no_args_is_help=True, add_completion=False)

RECORD_STAGES = ("motions", "retarget", "refine")


def records_folder(source: str) -> Path:
    """The records folder ``source`` names: a folder (an artifact or its ``records/``) or ``<stage>:<ref>``
    (``refine:latest``, ``retarget:6a4cb2bd``) of a record stage, resolved in the store."""
    from padhoi.artifacts import artifact_folder

    stage, _, ref = source.partition(":")
    if ref and stage in RECORD_STAGES and not Path(source).exists():
        folder = artifact_folder(source, stage)
    else:
        folder = Path(source).expanduser()
        if not folder.is_dir():
            raise typer.BadParameter(
                f"{source}: not a folder; give a records folder or {'|'.join(RECORD_STAGES)}:<latest|key prefix>"
            )
    return folder / "records" if (folder / "records").is_dir() else folder


@app.command("export")
def export(
    source: str = typer.Argument(
        ..., help="Records: a folder, or motions|retarget|refine:<latest|key prefix>."
    ),
    fmt: str = typer.Option(
        "npz",
        "--format",
        help="npz (AMASS/SMPL-H style), bvh (Y-up skeleton, cm), glb (animated glTF skeleton), "
        "humanml3d (263-d features, .npy, 20 fps) or csv (joints, object, contacts).",
    ),
    index: int | None = typer.Option(None, "-i", "--index", min=0, help="Only the record at this position."),
    name: str | None = typer.Option(None, "--name", help="Only the record with this name."),
    out: Path = typer.Option(Path("export"), "--out", help="Output folder (one file per record)."),
) -> None:
    """Export motion records to files other tools read (docs: padhoi/motion/export.py)."""
    from padhoi.motion.export import FORMATS, export_record
    from padhoi.motion.record import read_records

    if fmt not in FORMATS:
        raise typer.BadParameter(f"--format {fmt!r}: use one of {', '.join(FORMATS)}")
    folder = records_folder(source)
    records = read_records(folder, names=[name] if name else None)
    if index is not None:
        if index >= len(records):
            raise typer.BadParameter(
                f"--index {index}: {folder} holds {len(records)} records (0..{len(records) - 1})"
            )
        records = [records[index]]
    if not records:
        raise typer.BadParameter(f"{folder}: no records" + (f" named {name!r}" if name else ""))
    for rec in records:
        suffix = "npy" if fmt == "humanml3d" else fmt
        path = export_record(rec, fmt, out / f"{rec.name.replace('/', '__')}.{suffix}")
        typer.echo(f"{rec.name} -> {path} ({rec.num_frames} frames, {rec.fps:g} fps)")
