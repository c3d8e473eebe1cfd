"""``padhoi viz ...`` commands (typer). ``motion`` renders a motion clip as a stick-figure video."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

app = typer.Typer(help="Visual checks (videos/stills of motions).", no_args_is_help=True)


def _object_half_extents(obj_id: str | None) -> np.ndarray | None:
    if obj_id is None:
        return None
    if obj_id == "omomo_largebox":
        import trimesh

        from padhoi.motion.loaders import holosoma_largebox_mesh

        b = np.asarray(trimesh.load(holosoma_largebox_mesh(), force="mesh", process=False).bounds)
        return (b[1] - b[0]) / 2
    return np.array([0.2, 0.2, 0.2])  # unknown object: draw a 0.4 m placeholder cube


@app.command("motion")
def motion(
    spec: str = typer.Argument(..., help="'<kind>:<clip>', kind in deepmimic|omomo_demo|climb_demo|amass|omomo, e.g. deepmimic:walk"),
    out: Path = typer.Option(Path("motion.mp4"), help="Output .mp4 or .gif"),
    path: str = typer.Option(None, help="Data file/folder (default: the installed demo data for the kind)"),
    max_frames: int = typer.Option(150, help="Render at most this many frames (after stride)"),
    stride: int = typer.Option(1, help="Render every n-th frame"),
    size: int = typer.Option(400, help="Frame size in pixels"),
    still: list[int] = typer.Option([], help="Also save these rendered frame indices as PNG stills next to --out"),
) -> None:
    """Render one clip as a matplotlib 3D stick figure (+ object box) into an MP4/GIF."""
    import imageio.v2 as imageio

    from padhoi.motion.configuration_motion import MotionSourceConfig
    from padhoi.motion.loaders import load_source
    from padhoi.viz.skeleton import record_frames
    from padhoi.viz.video import write_video

    if ":" not in spec:
        raise typer.BadParameter(f"{spec!r}: use '<kind>:<clip>', e.g. deepmimic:walk or omomo_demo:sub3_largebox_003")
    kind, clip = spec.split(":", 1)
    try:
        src = MotionSourceConfig(name=kind, kind=kind, path=path, clips=(clip,))
        rec = load_source(src)[0]
    except Exception as exc:
        raise typer.BadParameter(str(exc)) from exc
    frames = record_frames(rec, _object_half_extents(rec.obj_id), stride=stride, max_frames=max_frames * stride, size_px=size)
    write_video(frames, out, fps=rec.fps / stride)
    for k in still:
        if 0 <= k < len(frames):
            imageio.imwrite(out.with_name(f"{out.stem}_f{k:04d}.png"), frames[k])
    typer.echo(f"wrote {out} ({len(frames)} frames, {rec.name}, {rec.skeleton})")


@app.command("episode")
def episode(
    path: Path = typer.Argument(..., help="Simulator episodes folder (rollouts artifact) or one chunk_*.npz"),
    index: int = typer.Option(0, "--index", "-i", help="Episode index (global order over chunks)"),
    out: Path = typer.Option(Path("episode.mp4"), help="Output .mp4 or .gif"),
    stride: int = typer.Option(1, help="Render every n-th frame"),
    max_frames: int = typer.Option(300, help="Render at most this many frames (after stride)"),
    width: int = typer.Option(480, help="Frame width, px"),
    height: int = typer.Option(360, help="Frame height, px"),
) -> None:
    """Render one simulator episode headless (MuJoCo EGL/OSMesa; matplotlib stick figure if no GL)."""
    from padhoi.sim.episode import read_episode
    from padhoi.viz.mujoco_render import render_episode
    from padhoi.viz.video import write_video

    try:
        ep = read_episode(path, index)
    except (FileNotFoundError, IndexError, ValueError) as exc:
        raise typer.BadParameter(str(exc)) from exc
    frames, backend = render_episode(ep, width=width, height=height, stride=stride, max_frames=max_frames)
    write_video(frames, out, fps=ep.fps / max(1, stride))
    typer.echo(f"wrote {out} ({len(frames)} frames, task={ep.task}, object={ep.object_id}, success={ep.success}, "
               f"renderer={backend})")


@app.callback()
def _main() -> None:
    """Visual checks."""
