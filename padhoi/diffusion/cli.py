"""``padhoi generate``: long-horizon HOI generation for an object, text and object waypoints.

Writes ``<out>/sequence.npz`` (SMPL-22 params: ``root_trans`` (pelvis, m), ``root_rot`` wxyz,
``local_rot (N, 21, 4)`` wxyz, ``joints (N, 24, 3)``, object ``obj_trans``/``obj_rot`` wxyz, ``fps``,
window starts, seam statistics), ``<out>/summary.json`` and ``<out>/video.mp4``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import typer

app = typer.Typer(help="HOI diffusion: generation.", no_args_is_help=True)


def parse_waypoints(text: str) -> np.ndarray:
    """``"x,y;x,y"`` (metres, world) → ``(K, 2)``."""
    try:
        pts = [[float(v) for v in p.split(",")] for p in text.replace(" ", "").split(";") if p]
    except ValueError:
        raise typer.BadParameter(f"--waypoints {text!r}: expected 'x,y;x,y;...' in metres") from None
    if not pts or any(len(p) != 2 for p in pts):
        raise typer.BadParameter(f"--waypoints {text!r}: expected 'x,y;x,y;...' (two numbers per waypoint)")
    return np.asarray(pts, np.float32)


def resolve_object(obj: str, objects_dir: Path | None) -> tuple[np.ndarray, float, str]:
    """``--object`` id (looked up in the objects artifact) or mesh path → (BPS (1024, 3), rest height z (m), name)."""
    path = Path(obj)
    if path.suffix.lower() in (".obj", ".ply", ".stl", ".glb", ".off") :
        if not path.exists():
            raise typer.BadParameter(f"--object {obj}: mesh file not found")
        import trimesh

        mesh = trimesh.load(path, force="mesh")
        mesh.apply_translation(-mesh.bounds.mean(0))  # object frame: AABB centre at the origin
        try:
            from padhoi.objects import bps_features  # type: ignore[attr-defined]
        except ImportError:
            raise typer.BadParameter("--object <mesh> needs padhoi.objects.bps_features (objects component); "
                                     "pass an object id with --objects instead") from None
        basis = None
        if objects_dir is not None and (objects_dir / "bps_basis.npy").exists():
            basis = np.load(objects_dir / "bps_basis.npy")
        bps = bps_features(mesh, basis) if basis is not None else bps_features(mesh)
        return np.asarray(bps, np.float32), float(mesh.extents[2] / 2), path.stem
    if objects_dir is None:
        raise typer.BadParameter(f"--object {obj!r} is an id: pass --objects <objects artifact dir> (or a mesh path)")
    from padhoi.dataset.build import load_object_table

    table = load_object_table(objects_dir)
    if obj not in table.ids:
        raise typer.BadParameter(f"--object {obj!r} not in {objects_dir}/catalog.json; known: {table.ids[:10]}...")
    catalog = json.loads((objects_dir / "catalog.json").read_text())
    entries = catalog["objects"] if isinstance(catalog, dict) else catalog
    extents = next(e for e in entries if str(e["object_id"]) == obj).get("extents", [0, 0, 0.4])
    return table.bps[table.index(obj)], float(extents[2]) / 2, obj


def write_skeleton_video(joints: np.ndarray, obj_trans: np.ndarray, path: Path, fps: float = 30.0) -> Path:
    """Video of the skeleton + object centre: ``padhoi.viz`` when present, else a matplotlib stick figure."""
    try:
        from padhoi.viz.video import render_skeleton_video  # type: ignore[attr-defined]

        return Path(render_skeleton_video(joints, path, fps=fps, object_positions=obj_trans))
    except (ImportError, TypeError):
        pass
    import imageio.v2 as imageio
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from padhoi.body.constants import SMPL_PARENTS

    lo, hi = joints.reshape(-1, 3).min(0) - 0.5, joints.reshape(-1, 3).max(0) + 0.5
    fig = plt.figure(figsize=(4, 4), dpi=80)
    ax = fig.add_subplot(projection="3d")
    path = path.with_suffix(".mp4")
    with imageio.get_writer(path, fps=fps, macro_block_size=1) as w:
        for t in range(0, len(joints), 2):
            ax.cla()
            ax.set_xlim(lo[0], hi[0]); ax.set_ylim(lo[1], hi[1]); ax.set_zlim(0, max(hi[2], 2.0))  # noqa: E702
            for j, p in enumerate(SMPL_PARENTS):
                if p >= 0:
                    ax.plot(*zip(joints[t, j], joints[t, p]), color="tab:blue")
            ax.scatter(*obj_trans[t], color="tab:orange", s=60)
            fig.canvas.draw()
            w.append_data(np.asarray(fig.canvas.buffer_rgba())[..., :3])
    plt.close(fig)
    return path


@app.command()
def generate(
    object: str = typer.Option(..., "--object", help="Object id (from --objects) or a mesh path (.obj/.ply/.stl)."),
    text: str = typer.Option(..., "--text", help="Prompt; several segments separated by '|' are spread over the frames."),
    waypoints: str = typer.Option(..., "--waypoints", help="Object xy waypoints 'x,y;x,y;...' (m, world); first = start."),
    frames: int = typer.Option(300, "--frames", min=2, help="Total frames (30 fps)."),
    out: Path = typer.Option(..., "--out", help="Output folder."),
    model: Path = typer.Option(..., "--model", help="Diffusion artifact folder (the 'diffusion' stage)."),
    objects: Path | None = typer.Option(None, "--objects", help="Objects artifact folder (for object ids)."),
    method: str = typer.Option("ddim", "--method", help="'ddim' or 'ddpm'."),
    steps: int = typer.Option(50, "--steps", min=1, help="DDIM steps."),
    seed: int = typer.Option(0, "--seed"),
    device: str = typer.Option("auto", "--device"),
    video: bool = typer.Option(True, "--video/--no-video"),
) -> None:
    """Generate a long-horizon interaction window by window and stitch it in the world frame."""
    import torch

    from padhoi.diffusion.long_horizon import LongHorizonPlan, features_to_smpl_params, generate_long_horizon
    from padhoi.diffusion.train import load_trained

    torch.set_num_threads(max(1, min(torch.get_num_threads(), 4)))
    if method not in ("ddim", "ddpm"):
        raise typer.BadParameter(f"--method {method!r}: use 'ddim' or 'ddpm'")
    trained = load_trained(model, device)
    bps, rest_z, name = resolve_object(object, objects)
    wps = parse_waypoints(waypoints)
    start = trained.start_frame[:216].copy()  # canonical human start pose (facing +X at the origin)
    start[0:3] = [wps[0, 0], wps[0, 1], rest_z]
    start[3:12] = np.eye(3, dtype=np.float32).reshape(-1)
    k = len(wps)
    wp_frames = np.round(np.linspace(0, frames - 1, k)).astype(int)[1:-1] if k > 2 else np.zeros(0, int)
    plan = LongHorizonPlan(frames=frames, start_frame=start, waypoint_frames=wp_frames, waypoint_xy=wps[1:-1] if k > 2 else np.zeros((0, 2)),
                           final_object_xyz=np.array([wps[-1, 0], wps[-1, 1], rest_z], np.float32),
                           texts=[t.strip() for t in text.split("|") if t.strip()], bps=bps)
    res = generate_long_horizon(trained.sampler, trained.text.encode, plan, overlap=trained.config.sampling.overlap,
                                method=method, steps=steps, seed=seed, progress=True)
    out.mkdir(parents=True, exist_ok=True)
    params = features_to_smpl_params(res.features)
    np.savez(out / "sequence.npz", **params, features=res.features, window_starts=np.array(res.starts),
             boundary_jump=res.boundary_jump, within_max=res.within_max, object=np.array(name),
             texts=np.array(res.texts))
    summary = {"frames": frames, "windows": len(res.starts), "window_starts": res.starts, "object": name,
               "max_joint_jump_at_seams_m": res.boundary_jump, "max_joint_jump_within_windows_m": res.within_max,
               "method": method, "steps": steps, "seed": seed}
    if video:
        summary["video"] = str(write_skeleton_video(params["joints"], params["obj_trans"], out / "video.mp4"))
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    typer.echo(json.dumps(summary, indent=2))


@app.callback()
def _main() -> None:
    """HOI diffusion commands."""
