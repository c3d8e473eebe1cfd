"""``padhoi dataset info|ls|show|verify`` — inspect a built dataset folder (the ``shards`` artifact)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from padhoi.artifacts import artifact_parser
from storage.episodic import EpisodeStoreError, StoreIntegrityError

if TYPE_CHECKING:
    from padhoi.dataset.store import HOIDataStore

app = typer.Typer(
    help="Inspect the hybrid HOI dataset (Zarr store + Parquet manifest).", no_args_is_help=True
)
console = Console()

StoreOpt = typer.Option(
    ...,
    "--store",
    help="Dataset: the shards artifact's folder, shards:latest or a key prefix (padhoi artifacts ls).",
    parser=artifact_parser("shards", as_path=True),
)


def _open(store: Path) -> HOIDataStore:
    from padhoi.dataset.store import DatasetError, HOIDataStore  # heavy: torch, zarr

    try:
        return HOIDataStore(store)
    except (
        StoreIntegrityError
    ) as exc:  # found at open (a missing or truncated shard file): corrupt, as in verify
        console.print(f"[red]corrupt:[/red] {exc}")
        raise typer.Exit(2) from exc
    except (DatasetError, EpisodeStoreError) as exc:
        console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(1) from exc


def _dir_size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def plot_histograms(ds: HOIDataStore, out: Path) -> Path:
    """PNG with the episode-length histogram (per source) and the episode count per task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    df = ds.episodes_frame()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for src in sorted(df["source"].unique()):
        axes[0].hist(df.loc[df["source"] == src, "length"], bins=20, alpha=0.6, label=src)
    axes[0].set(xlabel="episode length (frames)", ylabel="episodes", title="Episode lengths")
    if len(df):
        axes[0].legend()
    tasks = Counter(df["task"].replace("", "(none)"))
    axes[1].bar(list(tasks), list(tasks.values()), color="tab:green")
    axes[1].set(ylabel="episodes", title="Tasks")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


@app.command()
def info(
    store: Path = StoreOpt,
    plot: Path | None = typer.Option(None, "--plot", help="Write a PNG of length and task histograms here."),
) -> None:
    """Summary table: episodes, frames, sources, tasks, splits, objects, size."""
    ds = _open(store)
    df = ds.episodes_frame()
    r = ds.reader
    t = Table(title=f"dataset {store}", show_header=True)
    t.add_column("field")
    t.add_column("value")
    size = _dir_size(store)
    t.add_row("schema", f"{r.schema} v{r.schema_version}")
    t.add_row("episodes / frames", f"{r.n_episodes} / {r.n_frames}")
    t.add_row("shards (frames each)", f"{r.n_shards} ({r.shard_frames})")
    t.add_row(
        "size", f"{size / 1e6:.2f} MB ({size / max(r.n_frames, 1) * 1000 / 1e6:.3f} MB per 1,000 frames)"
    )
    for col in ("source", "task", "split", "object_family"):
        t.add_row(
            f"by {col}", ", ".join(f"{k or '(none)'}: {v}" for k, v in sorted(Counter(df[col]).items()))
        )
    t.add_row("objects used / in table", f"{df['object_id'].nunique()} / {len(ds.object_index)}")
    t.add_row("texts", str(len(ds.texts)))
    if len(df):
        t.add_row(
            "length min/median/max",
            f"{df['length'].min()} / {int(df['length'].median())} / {df['length'].max()}",
        )
        t.add_row("mean contact ratio", f"{df['contact_ratio'].mean():.3f}")
        pen = df["penetration_m"].dropna()
        t.add_row("mean penetration (m)", f"{pen.mean():.4f}" if len(pen) else "n/a")
        succ = df["success"].dropna()
        t.add_row("sim success rate", f"{succ.astype(float).mean():.3f}" if len(succ) else "n/a")
    console.print(t)
    if plot is not None:
        console.print(f"plot: {plot_histograms(ds, plot)}")


@app.command("ls")
def ls_(
    store: Path = StoreOpt,
    split: str | None = typer.Option(None, help="Only this split (train/val/test_unseen/unused)."),
    source: str | None = typer.Option(None, help="Only this source (real/sim)."),
    task: str | None = typer.Option(None, help="Only this task."),
    limit: int = typer.Option(50, min=1, help="Rows to show at most."),
) -> None:
    """List episodes (id, source, task, object, split, length, quality)."""
    df = _open(store).episodes_frame()
    for col, val in (("split", split), ("source", source), ("task", task)):
        if val is not None:
            df = df[df[col] == val]
    t = Table(title=f"{len(df)} episodes")
    for c in (
        "episode",
        "episode_id",
        "source",
        "task",
        "object_id",
        "split",
        "length",
        "contact_ratio",
        "success",
    ):
        t.add_column(c)
    for _, row in df.head(limit).iterrows():
        t.add_row(
            str(row["episode"]),
            row["episode_id"],
            row["source"],
            row["task"],
            row["object_id"],
            row["split"],
            str(row["length"]),
            f"{row['contact_ratio']:.2f}",
            "" if row["success"] is None else str(row["success"]),
        )
    console.print(t)


@app.command()
def show(
    episode: str = typer.Argument(..., help="Episode index or episode_id."),
    store: Path = StoreOpt,
    plot: Path | None = typer.Option(
        None, "--plot", help="Write a PNG of the root and object xy paths here."
    ),
) -> None:
    """One episode: manifest row, text, motion extents, contact timeline summary."""
    ds = _open(store)
    try:
        i = ds.find_episode(episode)
    except KeyError as exc:
        console.print(f"[red]error:[/red] {exc.args[0]}")
        raise typer.Exit(1) from exc
    row = ds.episodes.slice(i, 1).to_pylist()[0]
    arrays = ds.reader.read_episode(i)
    t = Table(title=f"episode {i}: {row['episode_id']}")
    t.add_column("field")
    t.add_column("value")
    for k, v in row.items():
        t.add_row(k, str(v))
    root, obj = arrays["root_trans"], arrays["obj_trans"]
    t.add_row("root path length (m)", f"{np.linalg.norm(np.diff(root[:, :2], axis=0), axis=-1).sum():.2f}")
    t.add_row("object displacement (m)", f"{np.linalg.norm(obj[-1] - obj[0]):.2f}")
    t.add_row("object height min/max (m)", f"{obj[:, 2].min():.2f} / {obj[:, 2].max():.2f}")
    c = arrays["contacts"].astype(bool)
    t.add_row("contact frames L/R/either", f"{c[:, 0].sum()} / {c[:, 1].sum()} / {c[:, :2].any(-1).sum()}")
    console.print(t)
    if plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 5))
        ax.plot(root[:, 0], root[:, 1], label="pelvis")
        ax.plot(obj[:, 0], obj[:, 1], label="object")
        ax.scatter(obj[0, 0], obj[0, 1], marker="o", c="k", s=15)
        ax.set(aspect="equal", xlabel="x (m)", ylabel="y (m)", title=row["episode_id"])
        ax.legend()
        plot.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(plot, dpi=90)
        plt.close(fig)
        console.print(f"plot: {plot}")


@app.command()
def report(
    store: Path = StoreOpt,
    out: Path = typer.Option(
        Path("dataset_report"), "--out", help="Output folder (index.html, strips/, lengths.png)."
    ),
    max_strips: int = typer.Option(
        24, "--max-strips", min=0, help="Episodes that get a frame strip (the first N)."
    ),
) -> None:
    """A static HTML report: episode table with filters, frame strips, length histogram (open index.html)."""
    from padhoi.dataset.report import write_report

    index = write_report(_open(store).path, out, max_strips)
    console.print(f"report: {index}")


@app.command()
def verify(
    store: Path = StoreOpt,
    checksums: bool = typer.Option(True, help="Recompute per-shard sha256 (slower, reads everything)."),
) -> None:
    """Check the store against what was recorded at write time and the manifest against the store."""
    ds = _open(store)
    try:
        rep = ds.verify(checksums=checksums)
    except EpisodeStoreError as exc:
        console.print(f"[red]corrupt:[/red] {exc}")
        raise typer.Exit(2) from exc
    console.print(
        f"[green]ok[/green] {rep['episodes']} episodes, {rep['frames']} frames, {rep['shards']} shards"
    )
