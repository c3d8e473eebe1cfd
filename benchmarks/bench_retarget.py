"""Retargeting throughput on CPU: coarse inference frames/s (paper-size model) and refinement seconds
per 300-frame episode. Body: the synthetic SMPL-H-format test body (tests/retarget/conftest.py,
~400 vertices) unless --anny is given (13,718 vertices; needs the anny build cache).

Side by side in the same run: one refinement iteration (energy + backward) the fast way (arm-chain FK,
subset skinning, SDF culling; what ``refine_motion`` runs) vs straight from the definitions (full FK and
skinning of every vertex, φ of every point; tests/retarget/test_retarget_fast_refine.py).

    python benchmarks/bench_retarget.py [--threads 2] [--iters 600] [--anny]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "retarget"))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--iters", type=int, default=600, help="refinement iterations in total (paper 200 + 400)")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--anny", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    from conftest import build_synthetic_smplh, synthetic_motion
    from test_retarget_fast_refine import _reference_terms

    from padhoi.objects.sdf import BoxUnionSDF
    from padhoi.retarget.apply import coarse_retarget
    from padhoi.retarget.configuration_retarget import CoarseModelConfig, RefineConfig
    from padhoi.retarget.modeling_retarget import CoarseRetargeter
    from padhoi.retarget.paired import Clip, humanoid_playback
    from padhoi.retarget.refine import refine_motion

    if args.anny:
        from padhoi.body.configuration_body import BodyConfig
        from padhoi.body.kinematic import load_body_model

        body = load_body_model(BodyConfig())
    else:
        from padhoi.body.smplx_backend import SmplxBody

        body = SmplxBody(build_synthetic_smplh(), "smplh")
    betas = np.zeros(body.num_betas, np.float32)
    clip = Clip("bench", 30.0, *synthetic_motion(args.frames, 0))
    joints, _, pos, quat = humanoid_playback(clip, body, betas)
    model = CoarseRetargeter(CoarseModelConfig()).eval()  # paper size: 256-d, 3 layers, 8 heads, window 40
    rows = []
    for batch in (256, 1024):
        coarse_retarget(model, body, betas, np.zeros(3), pos, quat, 30.0, batch)  # warm-up
        t0 = time.perf_counter()
        reps = 3
        for _ in range(reps):
            pose = coarse_retarget(model, body, betas, np.zeros(3), pos, quat, 30.0, batch)
        dt = (time.perf_counter() - t0) / reps
        rows.append((f"coarse inference (batch {batch}, incl. features+FK)", f"{args.frames / dt:,.0f} frames/s"))
    sdf = BoxUnionSDF(np.zeros((1, 3)), np.array([[0.2, 0.2, 0.2]]), np.eye(3)[None])
    obj_t = torch.as_tensor(joints[:, 22] + np.array([0.0, 0.0, -0.18]), dtype=torch.float32)
    contacts = np.zeros((args.frames, 2), bool)
    contacts[:, 0] = True
    cfg = RefineConfig(iters_no_contact=args.iters // 3, iters_contact=args.iters - args.iters // 3)
    from padhoi.retarget import refine as R

    b = torch.as_tensor(betas)
    obj_r = torch.eye(3).expand(args.frames, 3, 3)
    ev = R._Evaluator(body, pose.pelvis, pose.root_rot, pose.local_rot, b, obj_t, obj_r, sdf, cfg)
    with torch.no_grad():
        masks = R.contact_masks(ev(torch.zeros(args.frames, 8, 3), None, False)["hand_min_sdf"], contacts, cfg)
    delta = (0.02 * torch.randn(args.frames, 8, 3)).requires_grad_(True)
    ev(delta, masks, True, cull=True)
    body_ids = ev.body_subset.ids  # moving part of the body term (the reference skins these like the rest)

    def fast() -> None:
        ev(delta, masks, True, cull=True)["total"].backward()

    def reference() -> None:
        t = _reference_terms(body, pose.pelvis, pose.root_rot, pose.local_rot, b, delta, obj_t, obj_r, sdf, masks, cfg, body_ids)
        (t["hand"] + t["body"] + t["surf"] + t["close"] + t["plane"]).backward()

    per_iter = {}
    for name, fn in (("fast", fast), ("reference", reference)):
        fn()
        t0 = time.perf_counter()
        for _ in range(3):
            fn()
        per_iter[name] = (time.perf_counter() - t0) / 3
    rows.append(("one iteration, definitions (full FK + skin + φ of all points)", f"{1000 * per_iter['reference']:.0f} ms"))
    rows.append(("one iteration, fast path (refine_motion)", f"{1000 * per_iter['fast']:.0f} ms  "
                 f"({per_iter['reference'] / per_iter['fast']:.1f}x)"))
    t0 = time.perf_counter()
    res = refine_motion(body, pose.pelvis, pose.root_rot, pose.local_rot, torch.as_tensor(betas), obj_t,
                        torch.eye(3).expand(args.frames, 3, 3), sdf, contacts, cfg)
    dt = time.perf_counter() - t0
    rows.append((f"refinement ({args.iters} iters, {args.frames} frames, V={body.num_vertices})", f"{dt:.1f} s/episode"))
    rows.append(("refinement per iteration", f"{1000 * dt / args.iters:.1f} ms"))
    print(f"threads={args.threads}")
    w = max(len(r[0]) for r in rows)
    for name, val in rows:
        print(f"{name:<{w}}  {val}")
    print("refine figures:", {k: round(v, 4) if isinstance(v, float) else v for k, v in res.figures.items()})


if __name__ == "__main__":
    main()
