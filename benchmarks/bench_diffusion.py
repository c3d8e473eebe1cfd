"""Benchmark: diffusion training steps/s (fp32 vs bf16 autocast), seconds per 120-frame sample
DDPM-1000 vs DDIM-50 (same run, smoke and paper model sizes), and metric evaluation time per window
(``padhoi.diffusion.evaluation.score_window`` on the real OMOMO box's grid SDF and a procedural box).

Usage: python benchmarks/bench_diffusion.py [--sizes smoke,paper] [--threads 2] [--device cpu]
           [--paper-samples 1] [--hand-vertices]

Batched sampling only (issue 21): DDIM-``--steps`` s per window at each batch, fp32 and bf16 autocast, side by side,
with the overhead over steps × one forward and the bf16 sample's deviation from fp32:
       python benchmarks/bench_diffusion.py --sampling-only [--sizes paper] [--sample-batches 1,16] [--steps 50]

Long-horizon seams (issue 8) of a trained model instead:
       python benchmarks/bench_diffusion.py --long-horizon MODEL_DIR --objects OBJECTS_DIR [--object omomo_largebox]
           [--frames 330] [--waypoints "0.5,0;1.5,0;2.5,0.5;3.5,0.5"] [--blend 0,10] [--steps 50] [--seed 0]
           [--condition-window-end all|final_only] [--boundaries fixed|avoid_conditions]
prints, per seam-blend setting, the max joint jump at the seams (before and after the blend), in the blend zones,
and the max / median within windows (metres per frame, 30 fps) — the `padhoi generate` protocol — plus the same
maxima as joint speeds (m/s) and the model's training loss (mean of its last 5 logged points).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from padhoi.diffusion.configuration_diffusion import DenoiserConfig, ScheduleConfig
from padhoi.diffusion.losses import DenoiserLoss
from padhoi.diffusion.modeling_diffusion import HOIDenoiser, count_parameters
from padhoi.diffusion.sampling import HOISampler, Normalizer
from padhoi.diffusion.schedule import CosineSchedule

# model sizes and training micro-batch of the profiles (configs/smoke.toml, docs/paper.md#denoiser)
SIZES = {
    "smoke": (
        dict(
            d_model=64,
            num_layers=2,
            num_heads=2,
            head_dim=32,
            ff_dim=128,
            bps_hidden=64,
            bps_dim=32,
            dropout=0.0,
        ),
        8,
    ),
    "paper": (dict(), 32),
}


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def bench_train(
    cfg: DenoiserConfig, batch: int, device: torch.device, dtype: torch.dtype | None, steps: int
) -> float:
    """Optimiser steps/s of one micro-batch (120-frame windows, 216-d) with Adam."""
    model = HOIDenoiser(cfg).to(device)
    opt = torch.optim.Adam(model.parameters(), 2e-4)
    sched = CosineSchedule(ScheduleConfig())
    x0 = torch.randn(batch, 120, 216, device=device)
    mask = torch.zeros_like(x0, dtype=torch.bool)
    mask[:, 0] = True
    bps, text = torch.randn(batch, 1024, 3, device=device), torch.randn(batch, 384, device=device)
    lengths = torch.full((batch,), 120, device=device)
    basis = torch.randn(1024, 3).numpy()
    loss_fn = DenoiserLoss(
        torch.zeros(216).numpy(), torch.ones(216).numpy(), basis, device=device
    )  # all terms

    def step():
        opt.zero_grad()
        with torch.autocast(device.type, dtype=dtype or torch.float32, enabled=dtype is not None):
            loss, _ = loss_fn(model, sched, x0, mask, bps, text, lengths)
        loss.backward()
        opt.step()

    step()
    _sync(device)
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    _sync(device)
    return steps / (time.perf_counter() - t0)


def bench_sampling(
    cfg: DenoiserConfig, device: torch.device, runs: list[tuple[str, str, int, int]]
) -> dict[str, float]:
    """Seconds per 120-frame sample for (label, method, steps, batch) runs with a 1,000-step schedule."""
    sampler = HOISampler(
        HOIDenoiser(cfg), Normalizer(np.zeros(216), np.ones(216)), ScheduleConfig(num_steps=1000), device
    )
    out = {}
    for label, method, steps, batch in runs:
        known = np.zeros((batch, 120, 216), np.float32)
        mask = np.zeros_like(known, bool)
        mask[:, 0] = True
        args = (known, mask, np.zeros((batch, 1024, 3)), np.zeros((batch, 384)))
        sampler.sample(*args, method="ddim", steps=2)  # warm-up at this batch size
        _sync(device)
        t0 = time.perf_counter()
        sampler.sample(*args, method=method, steps=steps)
        _sync(device)
        out[label] = (time.perf_counter() - t0) / batch
    return out


def bench_batched_sampling(
    cfg: DenoiserConfig, device: torch.device, batches: list[int], steps: int = 50
) -> list[dict[str, float | int | str]]:
    """DDIM-``steps`` seconds per 120-frame window at each batch size, float32 and bf16 autocast, side by side
    (one sampler, one run): wall and process-CPU seconds per window, the overhead of sampling over ``steps`` ×
    one denoiser forward at that batch (CPU seconds of both; 1.0 = nothing but the forwards), and the bf16 sample's largest
    deviation from the float32 one (normalised feature units; an untrained model, so an upper-bound-ish figure)."""
    sampler = HOISampler(
        HOIDenoiser(cfg), Normalizer(np.zeros(216), np.ones(216)), ScheduleConfig(num_steps=1000), device
    )
    rows = []
    for batch in batches:
        known = np.zeros((batch, 120, 216), np.float32)
        mask = np.zeros_like(known, bool)
        mask[:, 0] = True
        args = (known, mask, np.zeros((batch, 1024, 3)), np.zeros((batch, 384)))
        x = torch.randn(batch, 120, 216, device=device)
        t = torch.full((batch,), 500, device=device)
        cond = torch.zeros_like(x)
        mask_t = torch.as_tensor(mask, device=device)
        bps, text = torch.zeros(batch, 1024, 3, device=device), torch.zeros(batch, 384, device=device)
        out = {}
        for label, bf16 in (("fp32", False), ("bf16 autocast", True)):
            sampler.sample(*args, method="ddim", steps=2, bf16=bf16)  # warm-up at this batch size
            with torch.no_grad(), torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16):
                sampler.model(x, t, cond, mask_t, bps, text)
                _sync(device)
                c0 = time.process_time()
                for _ in range(3):
                    sampler.model(x, t, cond, mask_t, bps, text)
                _sync(device)
                forward = (time.process_time() - c0) / 3  # CPU seconds: robust to other load on the core
            _sync(device)
            t0, c0 = time.perf_counter(), time.process_time()
            out[label] = sampler.sample(*args, method="ddim", steps=steps, seed=0, bf16=bf16)
            _sync(device)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            rows.append(
                {
                    "batch": batch,
                    "precision": label,
                    "s_per_window": wall / batch,
                    "cpu_s_per_window": cpu / batch,
                    "overhead_vs_forwards": cpu / (steps * forward),
                    "max_dev_vs_fp32": float(np.abs(out[label] - out["fp32"]).max()),
                }
            )
    return rows


def bench_metrics(windows: int = 32, hand_vertices: bool = False) -> dict[str, float]:
    """Seconds per 120-frame window of ``score_window`` (all CHOIS metrics) on real object SDFs."""
    from padhoi.dataset.features import condition_mask
    from padhoi.diffusion.evaluation import score_window
    from padhoi.diffusion.long_horizon import features_to_smpl_params
    from padhoi.objects import ObjectsConfig, build_library

    lib = build_library(
        ObjectsConfig.model_validate(
            {
                "boxes": {"count": 1},
                "tables": {"count": 0},
                "chairs": {"count": 0},
                "platforms": {"count": 0},
                "bps_surface_samples": 2000,
            }
        )
    )
    sdf = lambda oid, p: np.asarray(lib[oid].sdf(p), np.float64)  # noqa: E731
    rng = np.random.default_rng(0)
    from padhoi.geometry.rotations import matrix_to_rot6d

    def window() -> np.ndarray:
        f = np.zeros((120, 216), np.float32)
        f[:, 0:3] = rng.normal(scale=0.3, size=(120, 3)) + [0.5, 0, 0.4]
        f[:, 3:12] = np.eye(3).reshape(-1)
        f[:, 12:84] = (rng.normal(scale=0.3, size=(120, 24, 3)) + [0, 0, 0.9]).reshape(120, -1)
        f[:, 84:216] = np.tile(matrix_to_rot6d(np.eye(3)), (120, 22))
        return f

    mask = condition_mask(120, 120, 216)
    out = {}
    for oid, label in (
        (lib.ids[0], "procedural box (box-union SDF)"),
        ("omomo_largebox", "OMOMO large box (grid SDF)"),
    ):
        pairs = [(window(), window()) for _ in range(windows)]
        t0 = time.perf_counter()
        for p, g in pairs:
            score_window(p, g, mask, 120, oid, sdf)
        out[f"score_window, {label}, P_hand on hand joints"] = (time.perf_counter() - t0) / windows
    if hand_vertices:
        from padhoi.body.configuration_body import BodyConfig
        from padhoi.diffusion.stage import _hand_vertex_fn

        t0 = time.perf_counter()
        verts = _hand_vertex_fn(BodyConfig())
        out["body model load (anny, warm cache)"] = time.perf_counter() - t0
        pairs = [(window(), window()) for _ in range(4)]
        t0 = time.perf_counter()
        for p, g in pairs:
            score_window(p, g, mask, 120, "omomo_largebox", sdf, hand_vertices=verts)
        out["score_window, OMOMO large box, P_hand on skinned hand vertices"] = (
            time.perf_counter() - t0
        ) / len(pairs)
        features_to_smpl_params(pairs[0][0])
    return out


def bench_long_horizon(
    model_dir: str,
    objects_dir: str,
    object_id: str,
    frames: int,
    waypoints: str,
    text: str,
    blends: list[int],
    steps: int,
    seed: int,
    condition_window_end: str | None = None,
    boundaries: str | None = None,
) -> list[dict]:
    """Seam figures of ``padhoi generate`` (same plan construction) for each seam-blend setting."""
    from pathlib import Path

    from padhoi.diffusion.cli import parse_waypoints, resolve_object, start_state
    from padhoi.diffusion.long_horizon import LongHorizonPlan, generate_long_horizon
    from padhoi.diffusion.train import load_trained

    trained = load_trained(model_dir, "cpu")
    condition_window_end = condition_window_end or trained.config.sampling.condition_window_end
    boundaries = boundaries or trained.config.sampling.window_boundaries
    asset = resolve_object(object_id, Path(objects_dir))
    wps = parse_waypoints(waypoints)
    same = bool(trained.start_object_id) and trained.start_object_id == asset.object_id
    start = start_state(trained.start_frame, wps[0], asset.resting_height, keep_object_pose=same)
    k = len(wps)
    plan = LongHorizonPlan(
        frames=frames,
        start_frame=start,
        waypoint_frames=np.round(np.linspace(0, frames - 1, k)).astype(int)[1:-1],
        waypoint_xy=wps[1:-1],
        final_object_xyz=np.array([*wps[-1], start[2]], np.float32),
        texts=[text],
        bps=asset.bps,
    )
    losses = [v for _, v in json.loads((Path(model_dir) / "losses.json").read_text())["losses"]]
    from padhoi.safe_load import load_torch

    train_steps = int(load_torch(Path(model_dir) / "model.pt", map_location="cpu")["step"])
    fps = 30.0
    rows = []
    for blend in blends:
        t0 = time.perf_counter()
        res = generate_long_horizon(
            trained.sampler,
            trained.text.encode,
            plan,
            overlap=trained.config.sampling.overlap,
            steps=steps,
            seed=seed,
            blend_frames=blend,
            condition_window_end=condition_window_end,
            boundaries=boundaries,
        )
        fig = res.seam_figures()
        rows.append(
            {
                "train_steps": train_steps,
                "loss_last5": float(np.mean(losses[-5:])) if losses else float("nan"),
                "windows": len(res.starts),
                "window_end": condition_window_end,
                "boundaries": boundaries,
                "start_object_pose": "template" if same else "upright",
                **fig,
                "max_joint_speed_at_seams_mps": fig["max_joint_jump_at_seams_m"] * fps,
                "max_joint_speed_within_windows_mps": fig["max_joint_jump_within_windows_m"] * fps,
                "seconds": time.perf_counter() - t0,
            }
        )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument(
        "--long-horizon", metavar="MODEL_DIR", help="measure long-horizon seams of this diffusion artifact"
    )
    ap.add_argument("--objects", help="objects artifact folder (with --long-horizon)")
    ap.add_argument("--object", default="omomo_largebox")
    ap.add_argument("--frames", type=int, default=330)
    ap.add_argument("--waypoints", default="0.5,0;1.5,0;2.5,0.5;3.5,0.5")
    ap.add_argument(
        "--text", default="A person approaches a box, picks it up, and places it in the designated location."
    )
    ap.add_argument("--blend", default="0,10", help="comma list of seam-blend frames")
    ap.add_argument("--steps", type=int, default=50, help="DDIM steps")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--condition-window-end",
        default=None,
        choices=["all", "final_only"],
        help="long horizon: condition each window's last frame ('all') or only the sequence's ('final_only'); default: the model's sampling config",
    )
    ap.add_argument(
        "--boundaries",
        default=None,
        choices=["fixed", "avoid_conditions"],
        help="long horizon: fixed stride or windows shifted so no overlap frame is a conditioned one; "
        "default: the model's sampling config",
    )
    ap.add_argument("--sizes", default="smoke,paper", help="comma list of " + ",".join(SIZES))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--device", default="cpu")
    ap.add_argument(
        "--paper-samples",
        type=int,
        default=1,
        help="DDPM-1000 samples at the paper size (each ~minutes on CPU)",
    )
    ap.add_argument("--hand-vertices", action="store_true", help="also time P_hand on anny hand vertices")
    ap.add_argument(
        "--sampling-only",
        action="store_true",
        help="only batched DDIM sampling (fp32 and bf16 at --sample-batches, side by side) at --sizes",
    )
    ap.add_argument("--sample-batches", default="1,16", help="comma list of batch sizes of --sampling-only")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    if args.long_horizon:
        rows = bench_long_horizon(
            args.long_horizon,
            args.objects,
            args.object,
            args.frames,
            args.waypoints,
            args.text,
            [int(b) for b in args.blend.split(",")],
            args.steps,
            args.seed,
            args.condition_window_end,
            args.boundaries,
        )
        keys = list(rows[0])
        print("| " + " | ".join(keys) + " |\n|" + "---|" * len(keys))
        for r in rows:
            print(
                "| " + " | ".join(f"{v:.3f}" if isinstance(v, float) else str(v) for v in r.values()) + " |"
            )
        return
    device = torch.device(args.device)
    print(
        f"device={device} threads={args.threads} torch={torch.__version__} cpu_capability={torch.backends.cpu.get_cpu_capability()}"
    )
    if args.sampling_only:
        import os

        print(f"loadavg={os.getloadavg()[0]:.2f}")
        print(
            "| size | DDIM steps | batch | precision | s/window (wall) | CPU-s/window | CPU / (steps × forward) "
            "| max dev. vs fp32 |\n|---|---:|---:|---|---:|---:|---:|---:|"
        )
        for size in args.sizes.split(","):
            cfg = DenoiserConfig(**SIZES[size][0])
            batches = [int(b) for b in args.sample_batches.split(",")]
            for r in bench_batched_sampling(cfg, device, batches, args.steps):
                print(
                    f"| {size} | {args.steps} | {r['batch']} | {r['precision']} | {r['s_per_window']:.3f} "
                    f"| {r['cpu_s_per_window']:.3f} | {r['overhead_vs_forwards']:.2f} | {r['max_dev_vs_fp32']:.2e} |",
                    flush=True,
                )
        return
    print("| size | measurement | value |\n|---|---|---:|")
    for size in args.sizes.split(","):
        kw, batch = SIZES[size]
        cfg = DenoiserConfig(**kw)
        n = count_parameters(HOIDenoiser(cfg))
        steps = 20 if size == "smoke" else 4
        for label, dtype in (("fp32", None), ("bf16 autocast", torch.bfloat16)):
            sps = bench_train(cfg, batch, device, dtype, steps)
            print(
                f"| {size} ({n / 1e6:.2f}M params) | train steps/s, {label}, micro-batch {batch} | {sps:.2f} |",
                flush=True,
            )
        nb = 1 if size == "smoke" else args.paper_samples
        runs = [(f"DDPM-1000, batch {nb}", "ddpm", 1000, nb), (f"DDIM-50, batch {nb}", "ddim", 50, nb)]
        runs.append(("DDIM-50, batch 16", "ddim", 50, 16))  # batched sampling, beside batch 1 in the same run
        for label, sec in bench_sampling(cfg, device, runs).items():
            print(f"| {size} | s per 120-frame sample, {label} | {sec:.3f} |", flush=True)
    for label, sec in bench_metrics(hand_vertices=args.hand_vertices).items():
        print(f"| – | {label} | {sec * 1e3:.1f} ms |")


if __name__ == "__main__":
    main()
