"""Retargeting throughput on CPU: coarse inference frames/s (paper-size model) and refinement seconds
per 300-frame episode. Body: the synthetic SMPL-H-format test body (tests/retarget/conftest.py,
~400 vertices) unless --anny is given (13,718 vertices; needs the anny build cache).

Side by side in the same run:
* one refinement iteration (energy + backward) the fast way (arm-chain FK, subset skinning, SDF culling;
  what ``refine_motion`` runs) vs straight from the definitions (full FK and skinning of every vertex,
  φ of every point; :func:`reference_terms` below, the same definition the tests check against);
* the mapping+IK baseline (``mapping_ik``, rest joints computed once per call) vs the former loop that
  re-derived the shape's rest joints inside ``BodyModel.forward`` every iteration (:func:`reference_mapping_ik`).

    python benchmarks/bench_retarget.py [--threads 2] [--iters 600] [--ik-iters 200] [--anny]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from padhoi.body.constants import HUMANOID_TO_SMPL
from padhoi.geometry.rotations import axis_angle_to_matrix, matrix_to_rot6d, quat_to_matrix, rot6d_to_matrix
from padhoi.retarget import refine as R
from padhoi.retarget.arm_pose import REFINED_JOINTS
from padhoi.retarget.body_utils import forward_at_pelvis, hand_vertex_ids, pelvis_rest_offset
from padhoi.retarget.ik import sim_pelvis_position

# the synthetic SMPL-H-format test body and motion (tests/retarget/retarget_fixtures.py, a plain module
# shared with the retargeting tests' conftest; no test code is imported)
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "retarget"))


def reference_terms(body, pelvis, root, local, betas, delta, obj_t, obj_r, sdf, masks, cfg, body_ids):
    """The refinement energy terms straight from the definitions (module docstring of padhoi.retarget.refine):
    full ``BodyModel.forward``/``skin`` of every vertex, φ of every point. Returns the five terms."""
    full = local.clone()
    idx = torch.tensor(REFINED_JOINTS) - 1
    full[:, idx] = local[:, idx] @ axis_angle_to_matrix(delta)
    trans = pelvis - pelvis_rest_offset(body, betas)
    verts = body.skin(trans, root, full, betas)
    ids = hand_vertex_ids(body)
    phi = lambda p: R.sdf_world(sdf, p, obj_t, obj_r)  # noqa: E731
    lh, rh, lp, rp = (verts[:, ids[k]] for k in ("left_hand", "right_hand", "left_palm", "right_palm"))
    pl, pr, ppl, ppr = phi(lh), phi(rh), phi(lp), phi(rp)
    v, c = masks["valid"], masks["contact"]
    hand = 0.5 * (
        R.e_hand_pen(pl[:, None], v[:, :1], cfg.hand_pen_clamp)
        + R.e_hand_pen(pr[:, None], v[:, 1:], cfg.hand_pen_clamp)
    )
    body_pts = torch.gather(verts, 1, body_ids[..., None].expand(-1, -1, 3))
    surf = 0.5 * (
        R.e_surf(ppl[:, None], c[:, :1], cfg.weight_scale)
        + R.e_surf(ppr[:, None], c[:, 1:], cfg.weight_scale)
    )
    close = 0.5 * (
        R.e_close(pl[:, None], c[:, :1], cfg.strict_tau) + R.e_close(pr[:, None], c[:, 1:], cfg.strict_tau)
    )
    plane = 0.5 * (R.e_plane(ppl[:, None], c[:, :1]) + R.e_plane(ppr[:, None], c[:, 1:]))
    return {"hand": hand, "body": R.e_body_pen(phi(body_pts)), "surf": surf, "close": close, "plane": plane}


def reference_mapping_ik(body, betas, pelvis_offset, body_pos, body_quat, config) -> torch.Tensor:
    """The former ``mapping_ik`` loop (``forward_at_pelvis`` per iteration, i.e. ``body.rest_joints(betas)``
    recomputed every time). Returns the solved joints ``(T, 24, 3)``."""
    f = torch.float32
    pos, quat = torch.as_tensor(body_pos, dtype=f), torch.as_tensor(body_quat, dtype=f)
    b = torch.as_tensor(betas, dtype=f)
    pelvis = sim_pelvis_position(pos, quat, torch.as_tensor(pelvis_offset, dtype=f))
    t = pos.shape[0]
    targets = pos.clone()
    targets[:, 0] = pelvis
    idx = torch.tensor(HUMANOID_TO_SMPL)
    eye6 = matrix_to_rot6d(torch.eye(3, dtype=f))
    root6 = matrix_to_rot6d(quat_to_matrix(quat[:, 0])).clone().requires_grad_(True)
    local6 = eye6.expand(t, 21, 6).clone().requires_grad_(True)
    offset = pelvis_rest_offset(body, b)
    opt = torch.optim.Adam([root6, local6], lr=config.lr)
    for _ in range(config.iterations):
        joints, _, _ = forward_at_pelvis(
            body, pelvis, rot6d_to_matrix(root6), rot6d_to_matrix(local6), b, offset
        )
        loss = ((joints[:, idx] - targets) ** 2).sum(-1).mean() + config.pose_reg * (
            (local6 - eye6) ** 2
        ).mean()
        if config.smooth_reg > 0 and t > 2:
            loss = loss + config.smooth_reg * ((local6[2:] - 2 * local6[1:-1] + local6[:-2]) ** 2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    with torch.no_grad():
        return forward_at_pelvis(body, pelvis, rot6d_to_matrix(root6), rot6d_to_matrix(local6), b, offset)[0]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--iters", type=int, default=600, help="refinement iterations in total (paper 200 + 400)")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--ik-iters", type=int, default=200, help="mapping+IK baseline iterations")
    ap.add_argument("--anny", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    from retarget_fixtures import build_synthetic_smplh, synthetic_motion

    from padhoi.objects.sdf import BoxUnionSDF
    from padhoi.retarget.apply import coarse_retarget
    from padhoi.retarget.configuration_retarget import CoarseModelConfig, IKConfig, RefineConfig
    from padhoi.retarget.ik import mapping_ik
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
        rows.append(
            (f"coarse inference (batch {batch}, incl. features+FK)", f"{args.frames / dt:,.0f} frames/s")
        )
    ik_cfg = IKConfig(iterations=args.ik_iters)
    ik_times, ik_joints = {"former": float("inf"), "new": float("inf")}, {}
    for _ in range(2):  # alternating, best of 2 each
        for name, fn in (
            ("former", lambda: reference_mapping_ik(body, betas, np.zeros(3), pos, quat, ik_cfg)),
            ("new", lambda: mapping_ik(body, betas, np.zeros(3), pos, quat, ik_cfg).joints),
        ):
            t0 = time.perf_counter()
            ik_joints[name] = fn()
            ik_times[name] = min(ik_times[name], time.perf_counter() - t0)
    ik_diff = float((ik_joints["former"] - ik_joints["new"]).abs().max())
    rows.append(
        (
            f"mapping+IK, former loop ({args.ik_iters} iters, {args.frames} frames, best of 2)",
            f"{ik_times['former']:.2f} s",
        )
    )
    rows.append(
        (
            "mapping+IK, rest joints once per call (mapping_ik)",
            f"{ik_times['new']:.2f} s  ({ik_times['former'] / ik_times['new']:.2f}x, max |joint diff| {ik_diff:.1e} m)",
        )
    )
    sdf = BoxUnionSDF(np.zeros((1, 3)), np.array([[0.2, 0.2, 0.2]]), np.eye(3)[None])
    obj_t = torch.as_tensor(joints[:, 22] + np.array([0.0, 0.0, -0.18]), dtype=torch.float32)
    contacts = np.zeros((args.frames, 2), bool)
    contacts[:, 0] = True
    cfg = RefineConfig(iters_no_contact=args.iters // 3, iters_contact=args.iters - args.iters // 3)
    b = torch.as_tensor(betas)
    obj_r = torch.eye(3).expand(args.frames, 3, 3)
    ev = R._Evaluator(body, pose.pelvis, pose.root_rot, pose.local_rot, b, obj_t, obj_r, sdf, cfg)
    with torch.no_grad():
        masks = R.contact_masks(
            ev(torch.zeros(args.frames, 8, 3), None, False)["hand_min_sdf"], contacts, cfg
        )
    delta = (0.02 * torch.randn(args.frames, 8, 3)).requires_grad_(True)
    ev(delta, masks, True, cull=True)
    body_ids = ev.body_subset.ids  # moving part of the body term (the reference skins these like the rest)

    def fast() -> None:
        ev(delta, masks, True, cull=True)["total"].backward()

    def reference() -> None:
        t = reference_terms(
            body,
            pose.pelvis,
            pose.root_rot,
            pose.local_rot,
            b,
            delta,
            obj_t,
            obj_r,
            sdf,
            masks,
            cfg,
            body_ids,
        )
        (t["hand"] + t["body"] + t["surf"] + t["close"] + t["plane"]).backward()

    per_iter = {}
    for name, fn in (("fast", fast), ("reference", reference)):
        fn()
        t0 = time.perf_counter()
        for _ in range(3):
            fn()
        per_iter[name] = (time.perf_counter() - t0) / 3
    rows.append(
        (
            "one iteration, definitions (full FK + skin + φ of all points)",
            f"{1000 * per_iter['reference']:.0f} ms",
        )
    )
    rows.append(
        (
            "one iteration, fast path (refine_motion)",
            f"{1000 * per_iter['fast']:.0f} ms  ({per_iter['reference'] / per_iter['fast']:.1f}x)",
        )
    )
    t0 = time.perf_counter()
    res = refine_motion(
        body,
        pose.pelvis,
        pose.root_rot,
        pose.local_rot,
        torch.as_tensor(betas),
        obj_t,
        torch.eye(3).expand(args.frames, 3, 3),
        sdf,
        contacts,
        cfg,
    )
    dt = time.perf_counter() - t0
    rows.append(
        (
            f"refinement ({args.iters} iters, {args.frames} frames, V={body.num_vertices})",
            f"{dt:.1f} s/episode",
        )
    )
    rows.append(("refinement per iteration", f"{1000 * dt / args.iters:.1f} ms"))
    print(f"threads={args.threads}")
    w = max(len(r[0]) for r in rows)
    for name, val in rows:
        print(f"{name:<{w}}  {val}")
    print("refine figures:", {k: round(v, 4) if isinstance(v, float) else v for k, v in res.figures.items()})


if __name__ == "__main__":
    main()
