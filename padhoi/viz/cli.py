"""``padhoi viz ...`` commands (typer). ``record`` renders any record (motions/retarget/refine artifact, shards episode,
``padhoi generate`` output) as a skinned body mesh with its object (``padhoi.viz.mesh_render``); ``motion`` renders a
demo clip as a stick-figure video; ``episode`` a simulator rollout; ``dataset`` logs a built dataset's episodes to
Rerun (``padhoi.viz.rerun_browser``). Every video gets an 8-frame strip ``<out stem>_strip.png`` beside it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from padhoi.artifacts import artifact_parser
from padhoi.viz.rerun_browser import DEFAULT_MAX_EPISODES

app = typer.Typer(help="Visual checks (videos/stills of motions).", no_args_is_help=True)


def _object_half_extents(obj_id: str | None) -> np.ndarray | None:
    if obj_id is None:
        return None
    if obj_id == "omomo_largebox":
        import trimesh

        from padhoi.motion.source_common import holosoma_largebox_mesh

        b = np.asarray(trimesh.load(holosoma_largebox_mesh(), force="mesh", process=False).bounds)
        return (b[1] - b[0]) / 2
    return np.array([0.2, 0.2, 0.2])  # unknown object: draw a 0.4 m placeholder cube


@app.command("motion")
def motion(
    spec: str = typer.Argument(
        ...,
        help="'<kind>:<clip>', kind in deepmimic|omomo_demo|climb_demo|amass|omomo|authored|"
        "climb_ik, e.g. deepmimic:walk, authored:sit_down, climb_ik:mocap_climb_seq_3#0",
    ),
    out: Path = typer.Option(Path("motion.mp4"), help="Output .mp4 or .gif"),
    path: str = typer.Option(None, help="Data file/folder (default: the installed demo data for the kind)"),
    max_frames: int = typer.Option(150, help="Render at most this many frames (after stride)"),
    stride: int = typer.Option(1, help="Render every n-th frame"),
    size: int = typer.Option(400, help="Frame size in pixels"),
    still: list[int] = typer.Option(
        [], help="Also save these rendered frame indices as PNG stills next to --out"
    ),
    objects: str = typer.Option(
        "",
        help="authored clips: objects artifact folder whose chairs they are authored for "
        "(default: the built-in fallback chairs)",
    ),
    object_id: str = typer.Option("", help="authored clips: which chair (default: the first)"),
) -> None:
    """Render one clip as a matplotlib 3D stick figure (+ object box) into an MP4/GIF plus an 8-frame strip; authored
    clips (``authored:sit_down`` / ``authored:stand_up``) are played back in MuJoCo with their chair."""

    if spec.startswith("authored:"):
        _authored_motion(spec.split(":", 1)[1], out, objects, object_id, size, still)
        return
    if spec.startswith("climb_ik:"):
        _climb_ik_motion(spec.split(":", 1)[1], out, objects, size, still)
        return

    from padhoi.motion.configuration_motion import MotionSourceConfig
    from padhoi.motion.loaders import load_source
    from padhoi.viz.skeleton import record_frames

    if ":" not in spec:
        raise typer.BadParameter(
            f"{spec!r}: use '<kind>:<clip>', e.g. deepmimic:walk or omomo_demo:sub3_largebox_003"
        )
    kind, clip = spec.split(":", 1)
    try:
        src = MotionSourceConfig(name=kind, kind=kind, path=path, clips=(clip,))
        rec = load_source(src)[0]
    except Exception as exc:
        raise typer.BadParameter(str(exc)) from exc
    frames = record_frames(
        rec, _object_half_extents(rec.obj_id), stride=stride, max_frames=max_frames * stride, size_px=size
    )
    strip = _write_clip(frames, out, rec.fps / stride, still)
    typer.echo(f"wrote {out} and {strip} ({len(frames)} frames, {rec.name}, {rec.skeleton})")


def _authored_motion(clip: str, out: Path, objects: str, object_id: str, size: int, still: list[int]) -> None:
    from padhoi.sim.authored import AUTHORED_CLIPS, AuthoredReference, chair_scene
    from padhoi.sim.configuration_sim import SimConfig
    from padhoi.sim.tasks import get_task
    from padhoi.sim.vec_env import _as_scene_objects
    from padhoi.viz.mujoco_render import render_qpos

    if clip not in AUTHORED_CLIPS:
        raise typer.BadParameter(
            f"authored:{clip}: choose one of {[f'authored:{c}' for c in AUTHORED_CLIPS]}"
        )
    chairs = [o for o in _as_scene_objects(objects or None, get_task("sit")) if o.family == "chair"]
    if object_id:
        chairs = [o for o in chairs if o.object_id == object_id]
        if not chairs:
            raise typer.BadParameter(f"--object-id {object_id!r}: no such chair among the objects")
    if not chairs:
        raise typer.BadParameter(
            "no chairs among the objects: authored sit clips are made from a chair's geometry"
        )
    ref = AuthoredReference(chairs[:1], clips=(clip,))
    scene = chair_scene(chairs[0], SimConfig())
    frames, _ = render_qpos(
        scene.model,
        ref.motion.clips[0].qpos,
        width=size,
        height=size,
        distance=2.8,
        azimuth=90.0,
        elevation=-10.0,
    )
    strip = _write_clip(frames, out, ref.motion.clips[0].fps, still)
    chk = ref.checks[0]
    typer.echo(
        f"wrote {out} and {strip} ({len(frames)} frames, authored:{clip} on {chairs[0].object_id}; playback check: "
        f"penetration {chk['max_object_penetration_m'] * 100:.1f} cm, foot skate {chk['max_foot_skate_m'] * 100:.1f} cm, "
        f"joint-limit excess {chk['max_joint_limit_excess_rad']:.3f} rad)"
    )


def _write_clip(frames: list, out: Path, fps: float, still: list[int]) -> Path:
    """The clip's video at ``out``, an 8-frame strip ``<out>_strip.png`` beside it and the requested stills."""
    import imageio.v2 as imageio

    from padhoi.viz.video import write_video_and_strip

    _, strip = write_video_and_strip(frames, out, fps=fps)
    for k in still:
        if 0 <= k < len(frames):
            imageio.imwrite(out.with_name(f"{out.stem}_f{k:04d}.png"), frames[k])
    return strip


def _climb_ik_motion(segment: str, out: Path, objects: str, size: int, still: list[int]) -> None:
    from padhoi.motion.clip_ref import split_record_name
    from padhoi.sim.climb_reference import ClimbMocapReference
    from padhoi.sim.scene import fixed_object_scene
    from padhoi.sim.tasks import get_task
    from padhoi.sim.vec_env import _as_scene_objects
    from padhoi.viz.mujoco_render import render_qpos

    clip = segment.split("#")[0]
    try:
        ref = ClimbMocapReference(_as_scene_objects(objects or None, get_task("climb")), clips=[clip])
    except Exception as exc:  # unknown clip, no platforms, no climb found: say which
        raise typer.BadParameter(f"climb_ik:{segment}: {exc}") from exc
    names = [
        ref_.clip + rest for ref_, rest in (split_record_name(s.name) for s in ref.segments)
    ]  # '<clip>#<k>'
    if "#" in segment and segment not in names:
        raise typer.BadParameter(f"climb_ik:{segment}: segments of {clip} are {names}")
    i = names.index(segment) if "#" in segment else 0
    seg, pb = ref.segments[i], ref.motion.clips[i]
    scene = fixed_object_scene(ref.platforms[seg.object_id], ref.sim, seg.obj_pos)
    frames, _ = render_qpos(
        scene.model, pb.qpos, width=size, height=size, distance=3.2, azimuth=90.0, elevation=-10.0
    )
    strip = _write_clip(frames, out, pb.fps, still)
    chk = ref.checks[i]
    typer.echo(
        f"wrote {out} and {strip} ({len(frames)} frames, {seg.name} on {seg.object_id}; IK error mean "
        f"{seg.ik_error_m.mean() * 100:.1f} cm; playback check: platform penetration "
        f"{chk['max_object_penetration_m'] * 100:.1f} cm, foot skate {chk['max_foot_skate_m'] * 100:.1f} cm)"
    )


@app.command("episode")
def episode(
    path: Path = typer.Argument(..., help="Simulator episodes folder (rollouts artifact) or one chunk_*.npz"),
    index: int = typer.Option(0, "--index", "-i", help="Episode index (global order over chunks)"),
    out: Path = typer.Option(Path("episode.mp4"), help="Output .mp4 or .gif"),
    stride: int = typer.Option(1, help="Render every n-th frame"),
    max_frames: int = typer.Option(300, help="Render at most this many frames (after stride)"),
    width: int = typer.Option(640, help="Frame width, px"),
    height: int = typer.Option(480, help="Frame height, px (at 480 the 1.7 m humanoid is ~220 px tall)"),
) -> None:
    """Render one simulator episode headless (MuJoCo EGL/OSMesa; matplotlib stick figure if no GL), plus an
    8-frame strip beside the video."""
    from padhoi.sim.episode import read_episode
    from padhoi.viz.mujoco_render import render_episode

    try:
        ep = read_episode(path, index)
    except (FileNotFoundError, IndexError, ValueError) as exc:
        raise typer.BadParameter(str(exc)) from exc
    frames, backend = render_episode(ep, width=width, height=height, stride=stride, max_frames=max_frames)
    strip = _write_clip(frames, out, ep.fps / max(1, stride), [])
    typer.echo(
        f"wrote {out} and {strip} ({len(frames)} frames, task={ep.task}, object={ep.object_id}, success={ep.success}, "
        f"renderer={backend})"
    )


@app.command("record")
def record(
    source: str = typer.Argument(
        ...,
        help="What to render: a motions/retarget/refine record artifact, a shards dataset, a `padhoi generate` "
        "output folder (sequence.npz) or one record .npz; a folder or a store reference (refine:latest, a key "
        "prefix: padhoi artifacts ls).",
    ),
    index: int = typer.Option(
        0, "--index", "-i", help="Record (file order), shards episode (store order) or generate sample index."
    ),
    out: Path = typer.Option(
        Path("record.mp4"), "--out", help="Output .mp4 or .gif; the strip goes to <stem>_strip.png"
    ),
    objects: str = typer.Option(
        "",
        "--objects",
        help="Objects artifact with the object meshes: folder, objects:latest or key prefix (default: the "
        "source's upstream objects artifact, else objects:latest of the store).",
        parser=artifact_parser("objects"),
    ),
    width: int = typer.Option(640, min=16, help="Frame width, px"),
    height: int = typer.Option(480, min=16, help="Frame height, px"),
    stride: int = typer.Option(1, min=1, help="Render every n-th frame (video at fps / n)"),
    max_frames: int = typer.Option(900, min=1, help="Render at most this many frames (after stride)"),
    azimuth: float = typer.Option(
        None, help="Camera azimuth, degrees (MuJoCo convention; default: front-side of the body)"
    ),
    elevation: float = typer.Option(-15.0, help="Camera elevation, degrees (negative looks down)"),
    shadows: bool = typer.Option(True, "--shadows/--no-shadows", help="Shadows (about 2x the frame time)"),
    skeleton: bool = typer.Option(
        False, "--skeleton", help="Draw the joints as a capsule skeleton instead of the skinned body mesh"
    ),
) -> None:
    """Render a record as the skinned body mesh (anny, or the configured body) with its object's mesh, from a
    fixed camera framing the whole motion, hand-contact markers and a frame counter; plus an 8-frame strip."""
    import time

    from padhoi.motion.record import MotionRecordError
    from padhoi.viz import mesh_render, render_sources

    t0 = time.perf_counter()
    try:
        src = render_sources.load_render_source(source, index)
        render_sources.attach_object_meshes(src, objects or None)
    except (FileNotFoundError, IndexError, ValueError, MotionRecordError) as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    body = None if skeleton else mesh_render.default_body_model()
    try:
        info = mesh_render.render_record_video(
            src,
            out,
            body,
            width,
            height,
            stride=stride,
            max_frames=max_frames,
            azimuth=azimuth,
            elevation=elevation,
            shadows=shadows,
        )
    except (RuntimeError, ValueError) as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(1) from None
    rec = src.record
    err = info["fk_joint_error_m"]
    objs = ", ".join(f"{k} ({v})" for k, v in info["objects"].items()) or "none"
    typer.echo(f"wrote {info['video']} and {info['strip']}")
    typer.echo(
        f"  {src.kind}: {src.where}; {rec.name}, {rec.num_frames} frames at {rec.fps:g} fps"
        + (f", text {rec.text!r}" if rec.text else "")
    )
    typer.echo(
        f"  body: {info['body']} ({info['betas']})"
        + ("" if err is None else f", max joint offset from the record's joints {err * 100:.1f} cm")
    )
    typer.echo(f"  objects: {objs}")
    typer.echo(
        f"  {info['frames']} frames {width}x{height}, hand contact on "
        f"{'n/a' if info['contact_frames'] is None else info['contact_frames']} of them, renderer "
        f"{info['renderer']}, {info['render_fps']:.1f} frames/s, {time.perf_counter() - t0:.1f} s in all"
    )


@app.command("dataset")
def dataset(
    shards: Path = typer.Argument(
        ...,
        help="Dataset: the shards artifact's folder, shards:latest or a key prefix (padhoi artifacts ls).",
        parser=artifact_parser("shards", as_path=True),
    ),
    episodes: str = typer.Option(
        "",
        "--episodes",
        help="Comma-separated store indices, e.g. 0,3,5 (default: the first --max-episodes).",
    ),
    max_episodes: int = typer.Option(
        DEFAULT_MAX_EPISODES, "--max-episodes", min=1, help="Without --episodes: log the first N episodes."
    ),
    objects: str = typer.Option(
        "",
        "--objects",
        help="Objects artifact with the meshes: folder, objects:latest or key prefix (default: the dataset's "
        "upstream objects artifact when beside it in the store, else the dataset's BPS surface points).",
        parser=artifact_parser("objects"),
    ),
    out: Path = typer.Option(
        None, "--out", help="Write the recording to this .rrd file (open: rerun <file>)."
    ),
    spawn: bool = typer.Option(False, "--spawn", help="Open the live Rerun viewer and stream to it."),
) -> None:
    """Browse a built dataset in Rerun: skeleton, object, hand contacts, text and signals per episode."""
    import time

    from padhoi.dataset.store import DatasetError
    from padhoi.viz.rerun_browser import log_dataset
    from storage.episodic import EpisodeStoreError

    if out is None and not spawn:
        raise typer.BadParameter("give --out browse.rrd to write a file, or --spawn for the live viewer")
    try:
        picked = [int(s) for s in episodes.split(",") if s.strip()] if episodes.strip() else None
    except ValueError:
        typer.echo(f"error: episodes: {episodes!r} is not a list of indices; give e.g. 0,3,5", err=True)
        raise typer.Exit(2) from None
    t0 = time.perf_counter()
    try:
        res = log_dataset(
            shards, out, picked, max_episodes=max_episodes, objects=objects or None, spawn=spawn
        )
    except ValueError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    except (DatasetError, EpisodeStoreError, ImportError, OSError) as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(1) from None
    where = (
        f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB)" if out is not None else "streamed to the viewer"
    )
    typer.echo(
        f"{where}: {len(res['episodes'])} episodes, {res['frames']} frames, objects from "
        f"{res['object_geometry']}, {time.perf_counter() - t0:.1f} s"
    )


@app.callback()
def _main() -> None:
    """Visual checks."""
