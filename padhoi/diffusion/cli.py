"""``padhoi generate``: long-horizon HOI generation for an object, text and object waypoints.

``--object`` is an object id of the objects artifact (``--objects``) or a mesh file of an unseen
object, turned into an asset by ``padhoi.objects.asset_from_mesh`` with the library's BPS basis
(``bps_basis.npy``; without ``--objects`` the default-seed basis ``make_bps_basis()``, which is what
the objects stage uses with default settings).

Writes ``<out>/sequence.npz`` (SMPL-22 params: ``root_trans`` (pelvis, m), ``root_rot`` wxyz,
``local_rot (N, 21, 4)`` wxyz, ``joints (N, 24, 3)``, object ``obj_trans``/``obj_rot`` wxyz, ``fps``,
window starts, seam statistics), ``<out>/summary.json`` (also printed: window starts and the seam figures of
``LongHorizonResult.seam_figures`` — max joint jump at the seams before/after the seam blend, max and median
joint jump within windows, metres per frame) and ``<out>/video.mp4`` (``padhoi.viz``
stick figure with the object's oriented box).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import typer

from padhoi.artifacts import artifact_parser

if TYPE_CHECKING:
    from padhoi.diffusion.plan import PlacedObject, PlanSpec
    from padhoi.objects import ObjectAsset

app = typer.Typer(help="HOI diffusion: generation.", no_args_is_help=True)

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".off")
MESH_SDF_RESOLUTION = (
    32  # grid SDF of a new mesh: generation reads only its BPS and extents, so keep it cheap
)


MAX_WAYPOINT_M = 1000.0  # metres: an object path beyond this is a typo, not a room


def parse_waypoints(text: str) -> np.ndarray:
    """``"x,y;x,y"`` (metres, world) → ``(K, 2)``."""
    try:
        pts = [[float(v) for v in p.split(",")] for p in text.replace(" ", "").split(";") if p]
    except ValueError:
        raise typer.BadParameter(f"--waypoints {text!r}: expected 'x,y;x,y;...' in metres") from None
    if not pts or any(len(p) != 2 for p in pts):
        raise typer.BadParameter(f"--waypoints {text!r}: expected 'x,y;x,y;...' (two numbers per waypoint)")
    arr = np.asarray(pts, np.float64)
    if not np.isfinite(arr).all() or np.abs(arr).max() > MAX_WAYPOINT_M:
        raise typer.BadParameter(
            f"--waypoints {text!r}: every coordinate must be a finite number within ±{MAX_WAYPOINT_M:g} m"
        )
    return arr.astype(np.float32)


def default_bps_basis() -> np.ndarray:
    """The BPS basis the ``objects`` stage builds with its default settings ``(1024, 3)``."""
    from padhoi.objects import ObjectsConfig, make_bps_basis

    cfg = ObjectsConfig()
    return make_bps_basis(cfg.bps_points, cfg.bps_radius, cfg.bps_seed)


def resolve_object(obj: str, objects_dir: Path | None) -> ObjectAsset:
    """``--object`` id (looked up in the objects artifact) or mesh path (new asset, library BPS basis)."""
    from padhoi.objects import asset_from_mesh, load_library

    library = load_library(objects_dir) if objects_dir is not None else None
    path = Path(obj)
    if path.suffix.lower() in MESH_SUFFIXES:
        if not path.is_file():
            raise typer.BadParameter(f"--object {obj}: mesh file not found")
        if library is not None:
            return library.new_asset(path, grid_resolution=MESH_SDF_RESOLUTION)
        return asset_from_mesh(path, default_bps_basis(), grid_resolution=MESH_SDF_RESOLUTION)
    if library is None:
        raise typer.BadParameter(
            f"--object {obj!r} is an id: pass --objects <objects artifact dir> (or a mesh path "
            f"ending in one of {', '.join(MESH_SUFFIXES)})"
        )
    if obj not in library:
        raise typer.BadParameter(
            f"--object {obj!r} not in {objects_dir}/catalog.json; known: {library.ids[:10]}..."
        )
    return library[obj]


def render_generation_video(
    params: dict[str, np.ndarray],
    objects_trans: np.ndarray,
    objects_quat: np.ndarray,
    objects: list[PlacedObject],
    path: Path,
    title: str = "",
    stride: int = 1,
    size_px: int = 400,
) -> Path:
    """Stick-figure video (``padhoi.viz``, a fixed camera framing the whole sequence) of generated SMPL params with
    every plan object as its oriented box (object-frame AABB = its extents; ``objects_trans (M, N, 3)`` /
    ``objects_quat (M, N, 4)`` wxyz: each where the plan has it at that frame); every ``stride``-th frame at ``fps / stride``, and always the last frame (the end is never skipped)."""
    from padhoi.viz.skeleton import render_skeleton_frames
    from padhoi.viz.video import write_video_and_strip

    n = len(params["joints"])
    sl = np.unique(np.append(np.arange(0, n, max(1, stride)), n - 1))
    contacts = params["contacts"][sl, :2] > 0.5 if "contacts" in params else None
    frames = render_skeleton_frames(
        params["joints"][sl],
        "smpl22",
        obj_trans=objects_trans[:, sl],
        obj_rot=objects_quat[:, sl],
        obj_half_extents=np.stack([np.asarray(o.extents) / 2 for o in objects]),
        contacts=contacts,
        title=title,
        size_px=size_px,
        follow=False,
    )
    return write_video_and_strip(frames, path, fps=float(params["fps"]) / max(1, stride))[0]


def start_state(
    template: np.ndarray, object_xy: np.ndarray, rest_height: float, keep_object_pose: bool = False
) -> np.ndarray:
    """World frame-0 features ``(216,)``: the training template's human pose (canonical: pelvis at the
    origin facing +X) moved rigidly so that the object sits at ``object_xy`` with the template's
    human-to-object offset. The object is upright (identity rotation) at ``rest_height``, unless
    ``keep_object_pose`` (the object is the template's own): then it keeps the template's rotation and
    height — the condition the model saw in training (an OMOMO box rests in its source orientation, far
    from identity; forcing identity made the first generated frame jump)."""
    from padhoi.dataset.features import FEATURE_DIM, OBJ_ROT, OBJ_TRANS, OBJ_XY, decanonicalize

    frame = np.asarray(template[:FEATURE_DIM], np.float64).copy()
    shift = np.asarray(object_xy, np.float64) - frame[OBJ_XY]
    world = decanonicalize(frame[None], np.array([0.0, shift[0], shift[1]]))[0]
    if not keep_object_pose:
        world[OBJ_TRANS] = [object_xy[0], object_xy[1], rest_height]
        world[OBJ_ROT] = np.eye(3).reshape(-1)
    return world.astype(np.float32)


def _plan_spec(
    plan: Path | None, object: str | None, text: str | None, waypoints: str | None, frames: int
) -> PlanSpec:
    """The plan file, or the one-segment plan of ``--object/--text/--waypoints/--frames``."""
    from padhoi.diffusion.plan import PlanSpec, SegmentSpec, load_plan

    flags = {"--object": object, "--text": text, "--waypoints": waypoints}
    if plan is not None:
        given = [k for k, v in flags.items() if v is not None]
        if given:
            raise typer.BadParameter(
                f"--plan {plan}: the plan file sets the segments; drop {', '.join(given)}"
            )
        try:
            return load_plan(plan)
        except ValueError as exc:
            raise typer.BadParameter(str(exc)) from None
    missing = [k for k, v in flags.items() if v is None]
    if missing:
        raise typer.BadParameter(f"pass {', '.join(missing)} (or --plan <plan.toml> for a multi-object plan)")
    wps = parse_waypoints(waypoints)
    seg = SegmentSpec(object=object, text=text, frames=frames, waypoints=[tuple(map(float, p)) for p in wps])
    if not seg.prompts():
        raise typer.BadParameter(f"--text {text!r}: give at least one prompt")
    return PlanSpec(segments=[seg])


def _summary_conditions(figures: list[dict]) -> dict[str, float]:
    """The worst condition error of any segment (one segment: its own)."""
    keys = ("start_error_m", "waypoint_error_max_m", "end_error_m")
    return {k: max(float(f[k]) for f in figures) for k in keys}


@app.command()
def generate(
    object: str | None = typer.Option(
        None, "--object", help="Object id (from --objects) or a mesh path (.obj/.ply/.stl/.glb/.off)."
    ),
    text: str | None = typer.Option(
        None, "--text", help="Prompt; several segments separated by '|' are spread over the frames."
    ),
    waypoints: str | None = typer.Option(
        None, "--waypoints", help="Object xy waypoints 'x,y;x,y;...' (m, world); first = start."
    ),
    frames: int = typer.Option(300, "--frames", min=2, help="Total frames (30 fps)."),
    plan: Path | None = typer.Option(
        None,
        "--plan",
        help="A multi-object plan (TOML, [[segments]] with object, text, frames, waypoints; see "
        "docs/generation.md) instead of --object/--text/--waypoints/--frames.",
    ),
    out: Path = typer.Option(..., "--out", help="Output folder."),
    model: Path = typer.Option(
        ...,
        "--model",
        help="Diffusion artifact: folder, diffusion:latest or key prefix (padhoi artifacts ls).",
        parser=artifact_parser("diffusion", as_path=True),
    ),
    objects: Path | None = typer.Option(
        None,
        "--objects",
        help="Objects artifact: folder, objects:latest or key prefix (ids; BPS basis for meshes).",
        parser=artifact_parser("objects", as_path=True),
    ),
    method: str = typer.Option("ddim", "--method", help="'ddim' or 'ddpm'."),
    steps: int = typer.Option(50, "--steps", min=1, help="DDIM steps."),
    seed: int = typer.Option(0, "--seed"),
    samples: int = typer.Option(
        1, "--samples", min=1, help="Sequences of the same plan, denoised together (one batch per window)."
    ),
    blend_frames: int | None = typer.Option(
        None,
        "--blend-frames",
        min=0,
        help="Frames after each window seam over which the model's jump is faded out (0 = off; default: the model's "
        "sampling.seam_blend).",
    ),
    inpaint: bool | None = typer.Option(
        None,
        "--inpaint/--no-inpaint",
        help="Hard-inpaint the start, waypoints and end into every step (default: the model's sampling.inpaint; "
        "without it they are model inputs, met as well as the model meets them).",
    ),
    precision: str | None = typer.Option(
        None,
        "--precision",
        help="'fp32' or 'bf16' (autocast; faster on AVX-512 BF16 CPUs and GPUs); default: the model's sampling.precision.",
    ),
    device: str = typer.Option("auto", "--device"),
    video: bool = typer.Option(True, "--video/--no-video"),
    video_stride: int = typer.Option(
        2, "--video-stride", min=1, help="Render every n-th frame (video at 30/n fps)."
    ),
) -> None:
    """Generate a long-horizon interaction window by window (segment by segment for a multi-object plan) and stitch
    it in the world frame."""
    import torch

    from padhoi.dataset.features import OBJ_ROT
    from padhoi.diffusion.long_horizon import features_to_smpl_params
    from padhoi.diffusion.plan import PlacedObject, generate_plan, object_rest_state
    from padhoi.diffusion.train import load_trained
    from padhoi.geometry.rotations import matrix_to_quat

    torch.set_num_threads(max(1, min(torch.get_num_threads(), 4)))
    if method not in ("ddim", "ddpm"):
        raise typer.BadParameter(f"--method {method!r}: use 'ddim' or 'ddpm'")
    if precision not in (None, "fp32", "bf16"):
        raise typer.BadParameter(f"--precision {precision!r}: use 'fp32' or 'bf16'")
    spec = _plan_spec(plan, object, text, waypoints, frames)
    trained = load_trained(model, device)
    want = trained.config.model.bps_points
    assets = []
    for seg in spec.segments:
        asset = resolve_object(seg.object, objects)
        if asset.bps.shape != (want, 3):
            raise typer.BadParameter(
                f"--object {seg.object}: BPS has shape {asset.bps.shape} but the model expects ({want}, 3); "
                "pass --objects with the objects artifact the model's dataset was built from"
            )
        assets.append(asset)
    first, asset0 = spec.segments[0], assets[0]
    placed = [PlacedObject(a.object_id, a.bps, np.asarray(a.extents), a.resting_height) for a in assets]
    same_object = bool(trained.start_object_id) and trained.start_object_id == asset0.object_id
    start = start_state(
        trained.start_frame,
        np.asarray(first.waypoints[0]),
        asset0.resting_height,
        keep_object_pose=same_object,
    )
    if not same_object and first.yaw_deg:
        start[OBJ_ROT] = object_rest_state(first, placed[0])[1].reshape(-1)
    blend = trained.config.sampling.seam_blend if blend_frames is None else blend_frames
    inpaint = trained.config.sampling.inpaint if inpaint is None else inpaint
    precision = precision or trained.config.sampling.precision
    results = generate_plan(
        trained.sampler,
        trained.text.encode,
        spec,
        placed,
        start,
        samples,
        overlap=trained.config.sampling.overlap,
        seed=seed,
        method=method,
        steps=steps,
        progress=True,
        blend_frames=blend,
        condition_window_end=trained.config.sampling.condition_window_end,
        boundaries=trained.config.sampling.window_boundaries,
        inpaint=inpaint,
        bf16=precision == "bf16",
    )
    ids = [a.object_id for a in assets]
    for i, res in enumerate(results):  # one sample: into --out; several: --out/sample_<i>/
        folder = out if samples == 1 else out / f"sample_{i:02d}"
        folder.mkdir(parents=True, exist_ok=True)
        params = features_to_smpl_params(res.features)
        objects_quat = matrix_to_quat(res.objects_rot.astype(np.float64)).astype(np.float32)  # (M, N, 4) wxyz
        st = res.seams
        np.savez(
            folder / "sequence.npz",
            **params,
            features=res.features,
            window_starts=np.array(res.window_starts),
            boundary_jump=st["seam_max"],
            within_max=st["within_max"],
            within_median=st["within_median"],
            raw_boundary_jump=res.raw_seam_max,
            per_frame_jump=st["jumps"],
            object=np.array(ids[0]),
            object_ids=np.array(ids),
            objects_trans=res.objects_trans,
            objects_rot=objects_quat,
            segment_index=res.segment_index,
            segment_offsets=np.array(res.segment_offsets),
            texts=np.array(res.texts),
        )
        summary = {
            "frames": spec.frames,
            "windows": len(res.window_starts),
            "window_starts": res.window_starts,
            "overlap": res.overlap,
            **({"object": ids[0]} if len(ids) == 1 else {}),
            "objects": ids,
            "object_source": [a.source for a in assets] if len(ids) > 1 else asset0.source,
            "start_object_pose": "training template" if same_object else "upright",
            "object_extents_m": [float(v) for v in asset0.extents],
            "max_joint_jump_at_seams_m": st["seam_max"],
            "max_joint_jump_within_windows_m": st["within_max"],
            "median_joint_jump_within_windows_m": st["within_median"],
            "max_joint_jump_at_seams_before_blend_m": res.raw_seam_max,
            "seam_blend_frames": int(blend),
            "max_joint_jump_in_seam_blend_zones_m": st["zone_max"],
            "max_joint_jump_at_segment_seams_m": max(res.segment_seam_jumps, default=0.0),
            "segment_seam_jumps_m": res.segment_seam_jumps,
            "segments": res.segment_figures,
            "method": method,
            "steps": steps,
            "seed": seed,
            "sample": i,
            "samples": samples,
            "conditions": "inpainted" if inpaint else "model inputs (not inpainted)",
            "precision": precision,
            **_summary_conditions(res.segment_figures),
        }
        if video:
            title = f"{' → '.join(ids)}, every {video_stride} frames"
            summary["video"] = str(
                render_generation_video(
                    params, res.objects_trans, objects_quat, placed, folder / "video.mp4", title, video_stride
                )
            )
        (folder / "summary.json").write_text(json.dumps(summary, indent=2))
        typer.echo(json.dumps(summary, indent=2))


@app.callback()
def _main() -> None:
    """HOI diffusion commands."""
