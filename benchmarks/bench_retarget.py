"""Retargeting throughput on CPU: coarse inference frames/s (paper-size model) and refinement seconds
per 300-frame episode. Body: the synthetic SMPL-H-format test body (tests/retarget/conftest.py,
~400 vertices) unless --anny is given (13,718 vertices; needs the anny build cache).

Side by side in the same run:
* coarse inference (features + network + FK, frames/s): the former per-window loop (``model.forward`` on a
  contiguous copy of every window; :func:`reference_coarse_retarget`) vs ``coarse_retarget`` (shared per-frame
  work, last layer on the decoded tokens only, oneDNN GEMMs, inference mode) in float32 and opt-in bf16, and
  ``coarse_retarget_many`` over 8 episodes; interleaved, best of ``--reps``; plus the largest rotation change of
  the fast paths vs the former loop (degrees; bf16 also on the shipped trained model);
* one refinement iteration (energy + backward) the fast way (arm-chain FK, subset skinning, SDF culling;
  what ``refine_motion`` runs) vs straight from the definitions (full FK and skinning of every vertex,
  φ of every point; :func:`reference_terms` below, the same definition the tests check against);
* the mapping+IK baseline (``mapping_ik``, rest joints computed once per call) vs the former loop that
  re-derived the shape's rest joints inside ``BodyModel.forward`` every iteration (:func:`reference_mapping_ik`).

    python benchmarks/bench_retarget.py [--threads 2] [--iters 600] [--ik-iters 200] [--anny] [--coarse-only]
        [--reps 5] [--decode-frames 1]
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
from padhoi.retarget.ik import PoseSolution, sim_pelvis_position

# the synthetic SMPL-H-format test body and motion, and the former coarse inference loop
# (tests/retarget/retarget_fixtures.py, a plain module shared with the retargeting tests; no test code is imported)
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "retarget"))


def reference_coarse_retarget(
    model, body, betas, pelvis_offset, body_pos, body_quat, fps, batch_size=256, decode_frames=1
) -> PoseSolution:
    """The former ``coarse_retarget``: features, then ``model.forward`` on a contiguous copy of every
    ``decode_frames``-th window (batched, no_grad), then FK. Returns the ``PoseSolution`` (T frames)."""
    from padhoi.body.humanoid import humanoid_features
    from padhoi.geometry.rotations import heading_angle, yaw_matrix

    feats = torch.as_tensor(
        humanoid_features(np.asarray(body_pos, np.float64), np.asarray(body_quat, np.float64), fps),
        dtype=torch.float32,
    )
    from retarget_fixtures import reference_predict_rotations

    f = torch.float32
    root_h, local = reference_predict_rotations(model, feats, batch_size, decode_frames)
    with torch.no_grad():
        pelvis_rot = quat_to_matrix(torch.as_tensor(np.asarray(body_quat)[:, 0], dtype=f))
        root = yaw_matrix(heading_angle(pelvis_rot)) @ root_h
        pelvis = sim_pelvis_position(
            torch.as_tensor(np.asarray(body_pos), dtype=f),
            torch.as_tensor(np.asarray(body_quat), dtype=f),
            torch.as_tensor(np.asarray(pelvis_offset), dtype=f),
        )
        joints, _, _ = forward_at_pelvis(body, pelvis, root, local, torch.as_tensor(betas, dtype=f))
    return PoseSolution(pelvis, root, local, joints)


def rotation_change_deg(a: torch.Tensor, b: torch.Tensor) -> float:
    """Largest angle [deg] between rotation matrices ``a``, ``b`` ``(..., 3, 3)``: 2·asin(‖a − b‖_F / 2√2),
    in float64 (the arccos-of-trace form has a ~0.03° floor in float32)."""
    fro = (a.double() - b.double()).flatten(-2).norm(dim=-1)
    return float(torch.rad2deg(2 * torch.asin((fro / (2 * 2**0.5)).clamp(max=1))).max())


def bench_coarse(model, body, betas, pos, quat, frames, reps, decode_frames, rows) -> PoseSolution:
    """Coarse inference rows (frames/s incl. features + FK, best of ``reps``, variants interleaved) and the
    rotation change of each fast variant vs the former loop. Returns the float32 fast path's pose."""
    from padhoi.retarget.apply import coarse_retarget, coarse_retarget_many

    z = np.zeros(3)
    many = [(pos, quat, 30.0)] * 8
    variants = {
        "former per-window loop (batch 256)": (
            lambda: reference_coarse_retarget(model, body, betas, z, pos, quat, 30.0, 256, decode_frames),
            frames,
        ),
    }
    for batch in (64, 256, 1024):
        variants[f"coarse_retarget fp32 (batch {batch})"] = (
            lambda b=batch: coarse_retarget(model, body, betas, z, pos, quat, 30.0, b, decode_frames),
            frames,
        )
    variants["coarse_retarget bf16 (batch 256, opt-in)"] = (
        lambda: coarse_retarget(model, body, betas, z, pos, quat, 30.0, 256, decode_frames, bf16=True),
        frames,
    )
    variants["coarse_retarget_many fp32, 8 episodes (batch 256)"] = (
        lambda: coarse_retarget_many(model, body, betas, z, many, 256, decode_frames)[0],
        8 * frames,
    )
    variants["coarse_retarget_many bf16, 8 episodes (batch 256)"] = (
        lambda: coarse_retarget_many(model, body, betas, z, many, 256, decode_frames, bf16=True)[0],
        8 * frames,
    )
    best = dict.fromkeys(variants, float("inf"))
    cpu = dict.fromkeys(
        variants, float("inf")
    )  # process CPU seconds of the best run (the other load excluded)
    poses = {}
    for name, (fn, _) in variants.items():
        poses[name] = fn()  # warm-up (and the pose compared below)
    for _ in range(reps):
        for name, (fn, _) in variants.items():
            t0, c0 = time.perf_counter(), time.process_time()
            fn()
            dt, dc = time.perf_counter() - t0, time.process_time() - c0
            if dt < best[name]:
                best[name], cpu[name] = dt, dc
    ref_name = next(iter(variants))
    ref = poses[ref_name]
    for name, (_, n_frames) in variants.items():
        fps = n_frames / best[name]
        extra = ""
        if name != ref_name:
            d = max(
                rotation_change_deg(poses[name].local_rot, ref.local_rot),
                rotation_change_deg(poses[name].root_rot, ref.root_rot),
            )
            extra = f"  ({fps * best[ref_name] / frames:.2f}x former; max rotation change {d:.1e} deg)"
        rows.append(
            (
                f"coarse {name}, incl. features+FK",
                f"{fps:,.0f} frames/s ({n_frames / cpu[name]:,.0f} per CPU-s){extra}",
            )
        )
    try:  # bf16 on a trained model (the shipped 64-d retargeter): the error a user sees
        from padhoi.retarget.modeling_retarget import load_model

        trained, _, _ = load_model(Path(__file__).resolve().parents[1] / "padhoi" / "assets" / "retargeter")
        a = coarse_retarget(trained, body, betas, z, pos, quat, 30.0, 256, decode_frames)
        b = coarse_retarget(trained, body, betas, z, pos, quat, 30.0, 256, decode_frames, bf16=True)
        rows.append(
            (
                "bf16 vs fp32 on the shipped trained retargeter (64-d): max rotation change",
                f"{max(rotation_change_deg(a.local_rot, b.local_rot), rotation_change_deg(a.root_rot, b.root_rot)):.2f} deg, "
                f"max joint change {float((a.joints - b.joints).abs().max()) * 100:.2f} cm",
            )
        )
    except FileNotFoundError as e:
        rows.append(("bf16 on the shipped trained retargeter", f"skipped ({e})"))
    return poses["coarse_retarget fp32 (batch 256)"]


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


def _print_rows(args: argparse.Namespace, rows: list[tuple[str, str]]) -> None:
    import os

    print(
        f"threads={args.threads} frames={args.frames} decode_frames={args.decode_frames} loadavg={os.getloadavg()[0]:.2f}"
    )
    w = max(len(r[0]) for r in rows)
    for name, val in rows:
        print(f"{name:<{w}}  {val}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--iters", type=int, default=600, help="refinement iterations in total (paper 200 + 400)")
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--ik-iters", type=int, default=200, help="mapping+IK baseline iterations")
    ap.add_argument("--anny", action="store_true")
    ap.add_argument("--coarse-only", action="store_true", help="only the coarse inference rows")
    ap.add_argument("--reps", type=int, default=5, help="timed repetitions of each coarse variant (best of)")
    ap.add_argument("--decode-frames", type=int, default=1, help="retarget.decode_frames of the coarse rows")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    from retarget_fixtures import build_synthetic_smplh, synthetic_motion

    from padhoi.objects.sdf import BoxUnionSDF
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
    pose = bench_coarse(model, body, betas, pos, quat, args.frames, args.reps, args.decode_frames, rows)
    if args.coarse_only:
        _print_rows(args, rows)
        return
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
    _print_rows(args, rows)
    print("refine figures:", {k: round(v, 4) if isinstance(v, float) else v for k, v in res.figures.items()})


if __name__ == "__main__":
    main()
