"""Retargeting quality table (Mapping+IK / Coarse / Coarse+Refine) for several refinement settings side by side.

Same inputs and metrics as ``padhoi stage retarget_eval -c smoke`` (the smoke profile's held-out OMOMO clip,
shipped coarse model, contacts by the 0.05 m rule), but Mapping+IK and the coarse pass run once and each
refinement setting (``--variant name:key=value,key=value``, keys of ``RefineConfig``) is timed on its own.
Per setting it also reports finger penetration on the refined contact frames: the median over (frame, hand)
of the nearest hand-vertex φ, the share of those entries deeper than 5 mm, and the median hand-joint φ.

    python benchmarks/bench_refine_quality.py --variant "80:iters_no_contact=20,iters_contact=60" \
        --variant "600:iters_no_contact=200,iters_contact=400" [--profile smoke] [--set section.key=value] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import numpy as np
import torch

from padhoi.body.kinematic import load_body_model
from padhoi.metrics import average_contact_scores, hand_contact, hand_signed_distance
from padhoi.motion.record import read_records
from padhoi.pipeline import Pipeline, load_config
from padhoi.retarget.apply import coarse_retarget
from padhoi.retarget.body_utils import forward_at_pelvis, hand_vertex_ids
from padhoi.retarget.configuration_retarget import RefineConfig
from padhoi.retarget.evaluate import VARIANTS, variant_metrics
from padhoi.retarget.ik import PoseSolution, mapping_ik
from padhoi.retarget.modeling_retarget import load_model
from padhoi.retarget.refine import refine_motion
from padhoi.retarget.stage import _library, _records_dir, heldout_eval_episodes


def _parse_value(text: str) -> Any:
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def parse_variant(spec: str) -> tuple[str, dict[str, Any]]:
    """``"name:key=value,key=value"`` → (name, overrides)."""
    name, _, rest = spec.partition(":")
    items = [kv.split("=", 1) for kv in rest.split(",") if kv]
    return name, {k.strip(): _parse_value(v.strip()) for k, v in items}


def finger_figures(
    body, pose: PoseSolution, betas: torch.Tensor, ep, contact: torch.Tensor
) -> dict[str, float]:
    """Penetration figures on the refined contact-mask entries ``contact (T,2)``: nearest hand-vertex φ (cm),
    share of entries with a vertex deeper than 5 mm, hand-joint φ (cm), mean depth of penetrating vertices (cm)."""
    ids = hand_vertex_ids(body)
    with torch.no_grad():
        _, _, verts = forward_at_pelvis(
            body, pose.pelvis, pose.root_rot, pose.local_rot, betas, vertices=True
        )
    c = contact.numpy()
    out: dict[str, float] = {}
    mins, joints_phi, deep = [], [], []
    for h, side in enumerate(("left_hand", "right_hand")):
        v = verts[:, ids[side]].numpy()
        local = np.einsum("tni,tij->tnj", v - ep.obj_trans[:, None], ep.obj_rot)
        phi = np.asarray(ep.sdf(local.reshape(-1, 3))).reshape(v.shape[:2])
        phi_j = hand_signed_distance(pose.joints.numpy(), ep.obj_trans, ep.obj_rot, ep.sdf)[:, h]
        sel = c[:, h]
        mins.append(phi.min(1)[sel])
        joints_phi.append(phi_j[sel])
        deep.append(np.maximum(-phi[sel], 0))
    m, jp = np.concatenate(mins), np.concatenate(joints_phi)
    d = np.concatenate([x.reshape(-1) for x in deep]) if deep else np.zeros(0)
    if m.size:
        out["contact_entries"] = int(m.size)
        out["median_nearest_vertex_phi_cm"] = float(np.median(m) * 100)
        out["share_deeper_5mm"] = float((m < -0.005).mean())
        out["median_hand_joint_phi_cm"] = float(np.median(jp) * 100)
        out["max_depth_cm"] = float(max(-m.min(), 0) * 100)
        out["mean_depth_contact_cm"] = float(d.mean() * 100)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--profile", default="smoke")
    ap.add_argument("--set", action="append", default=[], help="config override (as padhoi --set)")
    ap.add_argument(
        "--variant", action="append", required=True, help="name:key=value,... (RefineConfig keys)"
    )
    ap.add_argument("--ik-iters", type=int, default=300)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cfg = load_config(args.profile, args.set)
    pipe = Pipeline(cfg)
    runs = pipe.run(["motions", "retargeter", "body_shape", "objects"])
    local = {k: pipe.store.open_local(r.ref, verify=False) for k, r in runs.items()}
    body = load_body_model(cfg.body)
    model, betas, offset = load_model(local["retargeter"])
    held = json.loads((local["retargeter"] / "holdout.json").read_text())["held_out"]
    records = read_records(_records_dir(local["motions"]), names=held)
    ev_cfg = cfg.retarget_eval
    episodes = heldout_eval_episodes(records, body, betas, _library(local["objects"]))[: ev_cfg.max_episodes]
    b = torch.as_tensor(betas, dtype=torch.float32)
    ik_cfg = ev_cfg.ik.model_copy(update={"iterations": args.ik_iters})
    base = {}
    for ep in episodes:
        ik = mapping_ik(body, betas, offset, ep.body_pos, ep.body_quat, ik_cfg)
        coarse = coarse_retarget(model, body, betas, offset, ep.body_pos, ep.body_quat, ep.fps)
        contacts = hand_contact(
            hand_signed_distance(ep.gt_joints, ep.obj_trans, ep.obj_rot, ep.sdf), ev_cfg.contact_threshold
        )
        base[ep.name] = (ik, coarse, contacts)
    results: dict[str, Any] = {"episodes": [e.name for e in episodes], "rows": {}}

    def row(pose_list):
        per = [
            variant_metrics(body, p, b, e, ev_cfg.contact_threshold)
            for p, e in zip(pose_list, episodes, strict=False)
        ]
        c = average_contact_scores([r[0] for r in per])
        return {
            **c,
            "P_hand": float(np.mean([r[1] for r in per])),
            "MPJPE": float(np.mean([r[2] for r in per])),
        }

    results["rows"][VARIANTS[0]] = row([base[e.name][0] for e in episodes])
    results["rows"][VARIANTS[1]] = row([base[e.name][1] for e in episodes])
    for spec in args.variant:
        name, over = parse_variant(spec)
        rcfg = RefineConfig.model_validate({**cfg.refine.model_dump(), **over})
        poses, secs, cpu, figs = [], [], [], []
        for ep in episodes:
            _, coarse, contacts = base[ep.name]
            t0, c0 = time.perf_counter(), time.process_time()
            rr = refine_motion(
                body,
                coarse.pelvis,
                coarse.root_rot,
                coarse.local_rot,
                b,
                torch.as_tensor(ep.obj_trans, dtype=torch.float32),
                torch.as_tensor(ep.obj_rot, dtype=torch.float32),
                ep.sdf,
                contacts,
                rcfg,
            )
            secs.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            pose = PoseSolution(coarse.pelvis, coarse.root_rot, rr.local_rot, rr.joints)
            poses.append(pose)
            figs.append(finger_figures(body, pose, b, ep, rr.masks["contact"]))
            if name == args.variant[0].partition(":")[0]:
                results.setdefault("coarse_fingers", []).append(
                    finger_figures(body, coarse, b, ep, rr.masks["contact"])
                )
                results.setdefault("ik_fingers", []).append(
                    finger_figures(body, base[ep.name][0], b, ep, rr.masks["contact"])
                )
        r = row(poses)
        r["seconds_per_episode"] = float(np.mean(secs))
        r["cpu_seconds_per_episode"] = float(np.mean(cpu))
        r["fingers"] = figs
        results["rows"][f"Coarse+Refine {name}"] = r
        print(name, json.dumps(r), flush=True)
    cols = ("C_prec", "C_rec", "C_F1", "C_%", "P_hand", "MPJPE")
    print(
        "| variant | "
        + " | ".join(cols)
        + " | s/episode | median nearest-vertex φ (cm) | share > 5 mm deep | median joint φ (cm) |"
    )
    for k, r in results["rows"].items():
        f = (r.get("fingers") or [{}])[0]
        print(
            f"| {k} | "
            + " | ".join(f"{r[c]:.3f}" if c != "MPJPE" else f"{r[c]:.2f}" for c in cols)
            + f" | {r.get('seconds_per_episode', float('nan')):.1f} | {f.get('median_nearest_vertex_phi_cm', float('nan')):.2f}"
            + f" | {f.get('share_deeper_5mm', float('nan')):.2f} | {f.get('median_hand_joint_phi_cm', float('nan')):.2f} |"
        )
    if "coarse_fingers" in results:
        print("coarse fingers on the same contact entries:", results["coarse_fingers"])
        print("Mapping+IK (≈ ground truth) fingers on the same contact entries:", results["ik_fingers"])
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=2)


if __name__ == "__main__":
    main()
